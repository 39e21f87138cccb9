#!/usr/bin/env bash
# The rig stack without launch files: rig emulator + rig driver + a controller + the analyzer
# (+ the recorder) (the physical rig: give --ports to skip the emulator). By default the ROS
# nodes run composed, in one process (the torsion_ros container); --separate runs each node as
# its own process, the physical rig's deployment (the driver on the rig PC, the rest anywhere on
# the network). Every node reads its section of $LOG_DIR/params.yaml (one section per node).
# The analyzer sweeps with timebase stamps (the rig samples at the rate it achieves) in duty;
# the script waits until the sweep is done and prints where the result and the bag are.
#
#   scripts/rig.sh [CONTROLLER] [options] [-p key:=value ...]
#     CONTROLLER        torsion_control executable, e.g. p_controller (default: none = open loop,
#                       the analyzer injects duty at the plant input, with its weak PD loop)
#     --duration S      wall seconds to run at most (default 120; the sweep ends sooner)
#     --freqs LIST      sweep frequencies, rad/s, comma-separated (default 10,15,25,40,60,100,150;
#                       "" = the analyzer's log grid, e.g. -a w_min_rad_s:=20.0 -a w_max_rad_s:=350.0)
#     --amplitude A     excitation amplitude, duty (default 0.05)
#     --pole P          emulator drive pole, rad/s (0 = none; default the parameter set's; the thesis found ~70)
#     --emulator-params FILE   the emulator's plant: a parameter set (name or YAML) standing in for an
#                       unknown rig (default lofaro2008); with --pole its drive pole
#     --controller-config FILE controller YAML (e.g. from torsion design notch) instead of the shipped one
#     -a key:=value     analyzer parameter override (repeatable), e.g. -a w_min_rad_s:=20.0
#     -d key:=value     driver parameter override (repeatable), e.g. -d command_timeout_s:=1.0
#     --encoder-baud B  (default 9600)   --drive-baud B (default 38400)
#     --period S        driver minimum cycle period, s (default 0.007: the thesis' 142 Hz)
#     --ports M,L,D     use these serial ports (the real rig) instead of the emulator
#     --no-analyzer     do not start the analyzer
#     --no-bag          do not record a bag
#     --separate        each node its own process (default: driver, controller, recorder and
#                       analyzer in one container process)
#     -p key:=value     controller parameter override (repeatable)
#   Parts whose executables are not installed yet are skipped, saying so. Logs go to
#   $LOG_DIR (default a new /tmp/rig.XXXX); each part's last lines are printed at the end.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CTL=none
if [ $# -gt 0 ] && [[ $1 != -* ]]; then CTL=$1; shift; fi
DURATION=120 FREQS=10,15,25,40,60,100,150 AMP=0.05 BAG=1 POLE="" EBAUD=9600 DBAUD=38400 PERIOD=0.007 PORTS="" ANALYZER=1 SEPARATE=0 OVR=()
EPARAMS=lofaro2008 CCFG="" AOVR=() DOVR=()
while [ $# -gt 0 ]; do
  case $1 in
    --duration) DURATION=$2; shift 2;; --pole) POLE=$2; shift 2;;
    --encoder-baud) EBAUD=$2; shift 2;; --drive-baud) DBAUD=$2; shift 2;;
    --period) PERIOD=$2; shift 2;; --ports) PORTS=$2; shift 2;;
    --no-analyzer) ANALYZER=0; shift;; --separate) SEPARATE=1; shift;;
    --freqs) FREQS=$2; shift 2;; --amplitude) AMP=$2; shift 2;; --no-bag) BAG=0; shift;;
    -p) OVR+=(-p "$2"); shift 2;;
    -a) AOVR+=(-p "$2"); shift 2;; -d) DOVR+=(-p "$2"); shift 2;;
    --emulator-params) EPARAMS=$2; shift 2;; --controller-config) CCFG=$2; shift 2;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0;;
    *) echo "rig.sh: unknown option $1 (--help)" >&2; exit 2;;
  esac
done
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh" >/dev/null
LOG_DIR=${LOG_DIR:-$(mktemp -d /tmp/rig.XXXX)}
# a folder that holds a run is refused: its analyzer result would be printed as this run's
for f in analyzer_result.json bag params.yaml; do
  [ -e "$LOG_DIR/$f" ] && { echo "rig.sh: LOG_DIR $LOG_DIR holds a run ($f): give another LOG_DIR" >&2; exit 2; }
done
mkdir -p "$LOG_DIR"
LIB="$ROOT/install"
pids=()
# stop in reverse order (analyzer, controller, driver, then the emulator), so the driver
# leaves the drive at W 0 / DI before its ports go away
cleanup() {
  local i p
  for ((i=${#pids[@]}-1; i>=0; i--)); do
    p=${pids[$i]}
    kill -INT -- "-$p" 2>/dev/null || true
    for _ in $(seq 30); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
  done
}
trap cleanup EXIT
say() { printf '[rig.sh] %s\n' "$*"; }

# 1. serial ports: the emulator, or the real rig's
if [ -z "$PORTS" ]; then
  EMU="$LIB/torsion_rig_driver/lib/torsion_rig_driver/emulator"
  EARGS=(--params "$EPARAMS"); [ -n "$POLE" ] && EARGS+=(--drive-pole-rad-s "$POLE")
  setsid "$EMU" --dir "$LOG_DIR/ports" --ports-json "$LOG_DIR/ports.json" --trace "$LOG_DIR/drive_trace.jsonl" \
    "${EARGS[@]}" --encoder-baud "$EBAUD" --drive-baud "$DBAUD" >"$LOG_DIR/emulator.log" 2>&1 & pids+=($!)
  for _ in $(seq 300); do [ -f "$LOG_DIR/ports.json" ] && break; sleep 0.1; done
  [ -f "$LOG_DIR/ports.json" ] || { say "emulator did not start:"; cat "$LOG_DIR/emulator.log"; exit 1; }
  read -r M L D < <(python -c "import json,sys; j=json.load(open(sys.argv[1])); print(j['motor_encoder'], j['load_encoder'], j['drive'])" "$LOG_DIR/ports.json")
  say "emulator up ($EPARAMS, drive pole ${POLE:-of the set} rad/s): $M $L $D"
else
  IFS=, read -r M L D <<<"$PORTS"
  say "real rig ports: $M $L $D"
fi

# 2. the nodes: one params file, a section per node (what `--ros-args --params-file` reads, for a
# node of its own or in the container): the driver (state, joint_states, diagnostics; command in
# MODE_DUTY), a controller (duty-commanding), the recorder and the analyzer, when installed
PARAMS="$LOG_DIR/params.yaml"
# section NODE [-p k:=v ...]: a node's section header and its -p values as YAML (as rcl reads them)
section() {  # a later -p of the same key wins, as on a command line
  local node=$1 prev="" a k; shift
  local -A val=(); local order=()
  for a in "$@"; do
    if [ "$prev" = -p ]; then k=${a%%:=*}; [ -n "${val[$k]+x}" ] || order+=("$k"); val[$k]=${a#*:=}; fi
    prev=$a
  done
  printf '%s:\n  ros__parameters:\n' "$node"
  for k in "${order[@]}"; do printf '    %s: %s\n' "$k" "${val[$k]}"; done
}
# the driver's shipped file first (its section is rig_driver:), this run's sections after it
FILES=(--params-file "$LIB/torsion_rig_driver/share/torsion_rig_driver/config/driver.yaml" --params-file "$PARAMS")
section rig_driver -p "motor_port:=\"$M\"" -p "load_port:=\"$L\"" -p "drive_port:=\"$D\"" -p "encoder_baud:=$EBAUD" \
  -p "drive_baud:=$DBAUD" -p "period_s:=$PERIOD" "${DOVR[@]}" > "$PARAMS"
NODES=()
INJ=plant_input
if [ "$CTL" != none ]; then
  if [ -x "$LIB/torsion_control/lib/torsion_control/$CTL" ]; then
    CFG=${CCFG:-$LIB/torsion_control/share/torsion_control/config/${CTL%_controller}.yaml}
    # the controller file's parameters (whatever its section is called: /** reaches every node of a
    # container) as this controller's own section, then the -p overrides. With the analyzer sweeping
    # its reference: reference_lockstep true (State k answered with Reference k; without it the
    # controller may answer before Reference k is in, with k-1: one period of extra phase lag)
    python - "$CTL" "$CFG" "$ANALYZER" "${OVR[@]:-}" >> "$PARAMS" <<'PY'
import os
import sys

import yaml

from torsion.laws import read_node_yaml

node, cfg, analyzer, *ovr = sys.argv[1:]
params = read_node_yaml(cfg) if os.path.isfile(cfg) else {}
if analyzer == "1":
    params["reference_lockstep"] = True
for kv in (a for a in ovr if ":=" in a):            # -p key:=value, the value as YAML reads it
    k, _, v = kv.partition(":=")
    params[k] = yaml.safe_load(v)
print(yaml.safe_dump({node: {"ros__parameters": params}}), end="")
PY
    NODES+=("$CTL")
    INJ=reference
    say "controller $CTL (the rig takes MODE_DUTY commands: the controller must output duty)"
  else
    say "controller $CTL is not installed yet: skipped (open loop instead)"
  fi
fi
WAIT_SUBS=0
if [ $ANALYZER = 1 ] && [ $BAG = 1 ]; then
  section recorder -p "bag:=\"$LOG_DIR/bag\"" \
    -p 'topics:="state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,excitation:torsion_msgs/msg/Excitation,reference:torsion_msgs/msg/Reference"' >> "$PARAMS"
  NODES=(recorder "${NODES[@]}")
  WAIT_SUBS=1
  say "recorder: $LOG_DIR/bag"
fi
if [ $ANALYZER = 1 ]; then
  # timebase stamps: the excitation follows the State header stamps and the estimate is a
  # least-squares fit at the measured sample times (the rig's dt_s is measured and jitters);
  # control_period_s is the nominal period (the median achieved one must be within dt_factor 2).
  # plant_input: the weak PD loop in duty units (rigid-body pole ~30 rad/s design, ~5 rad/s real
  # with the back EMF) keeps the free chain from drifting.
  section analyzer -p "injection:=$INJ" -p input:=duty -p timebase:=stamps -p "control_period_s:=$PERIOD" \
    ${FREQS:+-p "frequencies_rad_s:=\"$FREQS\""} -p "amplitude:=$AMP" -p settle_s:=1.0 -p settle_periods:=2.0 \
    -p measure_periods:=4 -p refine:=false -p params:=lofaro2008 -p loop_w_rad_s:=30.0 -p command_limit:=0.9 \
    -p "wait_subscribers:=$WAIT_SUBS" -p start_delay_s:=0.5 \
    -p "result_file:=\"$LOG_DIR/analyzer_result.json\"" "${AOVR[@]}" >> "$PARAMS"
  # the analyzer before the controller: in one process a loop pass then carries State -> reference -> command
  if [ "${NODES[0]:-}" = recorder ]; then NODES=(recorder analyzer "${NODES[@]:1}"); else NODES=(analyzer "${NODES[@]}"); fi
  say "analyzer (injection $INJ, timebase stamps, duty amplitude $AMP, ${FREQS:-the analyzer grid} rad/s)"
fi
AN_PID=""
if [ $SEPARATE = 0 ]; then
  # one process; the driver last (it starts reading the rig at once); the run ends with the analyzer
  UNTIL=(); [ $ANALYZER = 1 ] && UNTIL=(--until analyzer)
  setsid "$LIB/torsion_ros/lib/torsion_ros/container" "${NODES[@]}" driver "${UNTIL[@]}" \
    --ros-args "${FILES[@]}" >"$LOG_DIR/container.log" 2>&1 & pids+=($!)
  [ $ANALYZER = 1 ] && AN_PID=$!
  say "container: ${NODES[*]} driver (period >= $PERIOD s), one process"
else
  setsid "$LIB/torsion_rig_driver/lib/torsion_rig_driver/driver" --ros-args "${FILES[@]}" \
    >"$LOG_DIR/driver.log" 2>&1 & pids+=($!)
  say "driver started (period >= $PERIOD s)"
  for n in "${NODES[@]}"; do
    log=$n; [ "$n" = "$CTL" ] && log=controller
    setsid "$LIB/torsion_control/lib/torsion_control/$n" --ros-args "${FILES[@]}" >"$LOG_DIR/$log.log" 2>&1 & pids+=($!)
    [ "$n" = analyzer ] && AN_PID=$!
    say "$n started"
  done
fi

say "running for at most $DURATION s; logs in $LOG_DIR"
end=$((SECONDS + ${DURATION%.*}))
while [ $SECONDS -lt $end ]; do
  if [ -n "$AN_PID" ] && ! kill -0 "$AN_PID" 2>/dev/null; then break; fi
  sleep 0.5
done
AN_RC=""
if [ -n "$AN_PID" ]; then
  if kill -0 "$AN_PID" 2>/dev/null; then say "the sweep did not finish within $DURATION s"; else wait "$AN_PID" && AN_RC=0 || AN_RC=$?; fi
fi
sleep 0.5
cleanup; trap - EXIT; sleep 1
for f in emulator container driver controller recorder analyzer; do
  [ -f "$LOG_DIR/$f.log" ] && { say "--- $f (last lines)"; tail -5 "$LOG_DIR/$f.log"; }
done
if [ -f "$LOG_DIR/analyzer_result.json" ]; then
  say "analyzer result (exit $AN_RC): $LOG_DIR/analyzer_result.json"
  python - "$LOG_DIR/analyzer_result.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print(f"[rig.sh] sweep {r['status']}{': ' + r['reason'] if r['reason'] else ''}")
for p in r["points"]:
    f = lambda k, fmt: format(p[k], fmt) if isinstance(p.get(k), (int, float)) else "   n/a"  # noqa: E731
    print(f"[rig.sh]   w {p['w_rad_s']:8.3f} rad/s  gain {f('gain_db', '8.3f')} dB  phase {f('phase_deg', '8.2f')} deg  "
          f"quality {f('quality_db', '6.1f')} dB  coherence {f('coherence', '.4f')}")
PY
  if [ $BAG = 1 ]; then
    say "bag: $LOG_DIR/bag   (offline: torsion bode $LOG_DIR/bag --model lofaro2008)"
    [ "$INJ" = plant_input ] && say "identify: torsion fit $LOG_DIR/bag --structure two-inertia --input duty --motor lofaro2008 --drive-pole --delay"
  fi
  [ "$AN_RC" = 0 ] || exit 3
else
  [ $ANALYZER = 1 ] && { say "no analyzer result"; exit 3; }
fi
exit 0

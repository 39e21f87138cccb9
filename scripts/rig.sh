#!/usr/bin/env bash
# The rig stack without launch files: rig emulator + rig driver + a controller + the analyzer,
# each its own process (the physical rig: give --ports to skip the emulator).
#
#   scripts/rig.sh [CONTROLLER] [options] [-p key:=value ...]
#     CONTROLLER        torsion_control executable, e.g. p_controller (default: none = open loop,
#                       the analyzer injects at the plant input)
#     --duration S      wall seconds to run (default 20)
#     --pole P          emulator drive pole, rad/s (default 0 = none; the thesis found ~70)
#     --encoder-baud B  (default 9600)   --drive-baud B (default 38400)
#     --period S        driver minimum cycle period, s (default 0.007: the thesis' 142 Hz)
#     --ports M,L,D     use these serial ports (the real rig) instead of the emulator
#     --no-analyzer     do not start the analyzer
#     -p key:=value     controller parameter override (repeatable)
#   Parts whose executables are not installed yet are skipped, saying so. Logs go to
#   $LOG_DIR (default a new /tmp/rig.XXXX); each part's last lines are printed at the end.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CTL=none
if [ $# -gt 0 ] && [[ $1 != -* ]]; then CTL=$1; shift; fi
DURATION=20 POLE=0 EBAUD=9600 DBAUD=38400 PERIOD=0.007 PORTS="" ANALYZER=1 OVR=()
while [ $# -gt 0 ]; do
  case $1 in
    --duration) DURATION=$2; shift 2;; --pole) POLE=$2; shift 2;;
    --encoder-baud) EBAUD=$2; shift 2;; --drive-baud) DBAUD=$2; shift 2;;
    --period) PERIOD=$2; shift 2;; --ports) PORTS=$2; shift 2;;
    --no-analyzer) ANALYZER=0; shift;;
    -p) OVR+=(-p "$2"); shift 2;;
    -h|--help) sed -n '2,17p' "$0"; exit 0;;
    *) echo "unknown option $1" >&2; exit 2;;
  esac
done
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh" >/dev/null
LOG_DIR=${LOG_DIR:-$(mktemp -d /tmp/rig.XXXX)}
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
  setsid "$EMU" --dir "$LOG_DIR/ports" --ports-json "$LOG_DIR/ports.json" --trace "$LOG_DIR/drive_trace.jsonl" \
    --drive-pole-rad-s "$POLE" --encoder-baud "$EBAUD" --drive-baud "$DBAUD" >"$LOG_DIR/emulator.log" 2>&1 & pids+=($!)
  for _ in $(seq 300); do [ -f "$LOG_DIR/ports.json" ] && break; sleep 0.1; done
  [ -f "$LOG_DIR/ports.json" ] || { say "emulator did not start:"; cat "$LOG_DIR/emulator.log"; exit 1; }
  read -r M L D < <(python -c "import json,sys; j=json.load(open(sys.argv[1])); print(j['motor_encoder'], j['load_encoder'], j['drive'])" "$LOG_DIR/ports.json")
  say "emulator up (drive pole ${POLE} rad/s): $M $L $D"
else
  IFS=, read -r M L D <<<"$PORTS"
  say "real rig ports: $M $L $D"
fi

# 2. the driver node (state, joint_states, diagnostics; command in MODE_DUTY)
setsid "$LIB/torsion_rig_driver/lib/torsion_rig_driver/driver" --ros-args \
  --params-file "$LIB/torsion_rig_driver/share/torsion_rig_driver/config/driver.yaml" \
  -p "motor_port:=$M" -p "load_port:=$L" -p "drive_port:=$D" -p "encoder_baud:=$EBAUD" -p "drive_baud:=$DBAUD" \
  -p "period_s:=$PERIOD" >"$LOG_DIR/driver.log" 2>&1 & pids+=($!)
say "driver started (period >= $PERIOD s)"

# 3. a controller (duty-commanding) and 4. the analyzer, when installed
INJ=plant_input
if [ "$CTL" != none ]; then
  EXE="$LIB/torsion_control/lib/torsion_control/$CTL"
  if [ -x "$EXE" ]; then
    CFG="$LIB/torsion_control/share/torsion_control/config/${CTL%_controller}.yaml"
    args=(--ros-args); [ -f "$CFG" ] && args+=(--params-file "$CFG")
    setsid "$EXE" "${args[@]}" "${OVR[@]}" >"$LOG_DIR/controller.log" 2>&1 & pids+=($!)
    INJ=reference
    say "controller $CTL started (the rig takes MODE_DUTY commands: the controller must output duty)"
  else
    say "controller $CTL is not installed yet: skipped (open loop instead)"
  fi
fi
if [ $ANALYZER = 1 ]; then
  EXE="$LIB/torsion_control/lib/torsion_control/analyzer"
  if [ -x "$EXE" ]; then
    setsid "$EXE" --ros-args -p "injection:=$INJ" -p input:=duty -p "control_period_s:=$PERIOD" \
      -p w_min_rad_s:=5.0 -p w_max_rad_s:=200.0 -p points_per_decade:=5.0 -p amplitude:=0.05 \
      -p "result_file:=$LOG_DIR/analyzer_result.json" >"$LOG_DIR/analyzer.log" 2>&1 & pids+=($!)
    say "analyzer started (injection $INJ, duty amplitude 0.05)"
  else
    say "analyzer is not installed yet: skipped"
  fi
fi

say "running for $DURATION s; logs in $LOG_DIR"
sleep "$DURATION"
cleanup; trap - EXIT; sleep 1
for f in emulator driver controller analyzer; do
  [ -f "$LOG_DIR/$f.log" ] && { say "--- $f (last lines)"; tail -5 "$LOG_DIR/$f.log"; }
done
[ -f "$LOG_DIR/analyzer_result.json" ] && say "analyzer result: $LOG_DIR/analyzer_result.json"
exit 0

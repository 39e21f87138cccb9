#!/usr/bin/env bash
# Plant + one controller + a reference publisher (+ the recorder), no launch files.
#
#   scripts/closed_loop.sh LAW [options] [-p key:=value ...]
#     LAW                 p | notch | lowpass | re | smc | modal (torsion_control/config/LAW.yaml)
#     --mode M            lockstep (default) | realtime
#     --ref R             step (default) | sine
#     --amplitude A       step height or sine amplitude, rad (default 0.01)
#     --w W               sine frequency, rad/s (default 20)
#     --duration S        simulated seconds (default 2)
#     --period S          control period, s (default: 1e-3; smc 1e-4; re 2e-6)
#     --params NAME       plant parameter set (default: the controller file's)
#     --input I           plant input (default: torque; voltage for re and for -p mode:=voltage)
#     --separate          each node its own process (default: one process, the torsion_ros container)
#     -p key:=value       controller parameter (repeatable; into its params section), e.g. -p kp:=10.0
#     -h, --help          this text
#   At the end it says what the loop did (from the bag it recorded: settled error, peak of th_a
#   and overshoot, the controller's faults, the plant's rejected and saturated commands).
#   Logs and the bag (state, command, reference, controller_status) go to $LOG_DIR (default a new
#   /tmp/closed_loop.XXXX). Exit status: the plant's (the container's), 3 if the controller faulted.
#   ROS_DOMAIN_ID: yours if set; otherwise a free one in 150..229 is claimed (flock on
#   /tmp/torsion-ros-domain-N.lock, as the test suite does) so runs never cross-talk.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; }
[ $# -ge 1 ] || { usage; exit 2; }
case $1 in -h|--help) usage; exit 0;; esac
LAW=$1; shift
case $LAW in p|notch|lowpass|re|smc|modal) ;; *) echo "closed_loop.sh: unknown law '$LAW' (--help)" >&2; exit 2;; esac
MODE=lockstep REF=step AMP=0.01 W=20 DURATION=2 PERIOD="" PARAMS="" INPUT="" SEPARATE=0 OVR=()
while [ $# -gt 0 ]; do
  case $1 in
    --mode) MODE=$2; shift 2;; --ref) REF=$2; shift 2;; --amplitude) AMP=$2; shift 2;;
    --w) W=$2; shift 2;; --duration) DURATION=$2; shift 2;; --period) PERIOD=$2; shift 2;;
    --params) PARAMS=$2; shift 2;; --input) INPUT=$2; shift 2;; --separate) SEPARATE=1; shift;;
    -p) OVR+=(-p "$2"); shift 2;;
    -h|--help) usage; exit 0;;
    *) echo "closed_loop.sh: unknown option $1 (--help)" >&2; exit 2;;
  esac
done
case $MODE in lockstep|realtime) ;; *) echo "closed_loop.sh: --mode must be lockstep or realtime" >&2; exit 2;; esac
case $REF in step|sine) ;; *) echo "closed_loop.sh: --ref must be step or sine" >&2; exit 2;; esac
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh" >/dev/null
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  for d in $(shuf -i 150-229); do
    exec {lockfd}>"/tmp/torsion-ros-domain-$d.lock"
    if flock -n "$lockfd"; then export ROS_DOMAIN_ID=$d; break; fi
    exec {lockfd}>&-
  done
fi
CFG="$ROOT/install/torsion_control/share/torsion_control/config/$LAW.yaml"
if [ -z "$PERIOD" ]; then case $LAW in smc) PERIOD=1e-4;; re) PERIOD=2e-6;; *) PERIOD=1e-3;; esac; fi
if [ -z "$INPUT" ]; then
  INPUT=torque
  [ "$LAW" = re ] && INPUT=voltage
  for o in "${OVR[@]:-}"; do [ "$o" = "mode:=voltage" ] && INPUT=voltage; done
fi
[ -n "$PARAMS" ] || PARAMS=$(python -c "import sys; from torsion.laws import read_node_yaml; print(read_node_yaml(sys.argv[1]).get('params', 'lofaro2008'))" "$CFG")
LOG_DIR=${LOG_DIR:-$(mktemp -d /tmp/closed_loop.XXXX)}
mkdir -p "$LOG_DIR"
rm -rf "$LOG_DIR/bag"
LIB="$ROOT/install"
LOCK=true; [ "$MODE" = lockstep ] || LOCK=false
# the plant starts once its State readers are matched: recorder, controller and (lockstep) reference
READERS=3; [ "$MODE" = lockstep ] || READERS=2
# one section per node: the controller file's parameters as the controller's own section (whatever
# that file's section is called: a /** section would reach every node of the container), then
# params.yaml with this run's settings for every node (read after it)
python -c "import sys, yaml; from torsion.laws import read_node_yaml; print(yaml.safe_dump({sys.argv[1]: {'ros__parameters': read_node_yaml(sys.argv[2])}}), end='')" \
  "${LAW}_controller" "$CFG" > "$LOG_DIR/controller.yaml"
cat > "$LOG_DIR/params.yaml" <<YAML
plant:
  ros__parameters: {params: "$PARAMS", input: $INPUT, mode: $MODE, control_period_s: $PERIOD, duration_s: $DURATION,
                    wait_for_subscribers: $READERS}
${LAW}_controller:
  ros__parameters:
    reference_lockstep: $LOCK
    use_sim_time: true
$(for o in "${OVR[@]:-}"; do [ "$o" = -p ] || [ -z "$o" ] || printf '    %s: %s\n' "${o%%:=*}" "${o#*:=}"; done)
reference:
  ros__parameters: {kind: $REF, amplitude: $AMP, w_rad_s: $W, lockstep: $LOCK, use_sim_time: true}
recorder:
  ros__parameters: {bag: "$LOG_DIR/bag", topics: "state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,reference:torsion_msgs/msg/Reference,controller_status:torsion_msgs/msg/ControllerStatus"}
YAML
pids=()
cleanup() {  # SIGINT each process group, SIGKILL what is left after 5 s
  for p in "${pids[@]:-}"; do [ -n "$p" ] && kill -INT -- "-$p" 2>/dev/null || true; done
  for _ in $(seq 50); do
    alive=0; for p in "${pids[@]:-}"; do [ -n "$p" ] && kill -0 -- "-$p" 2>/dev/null && alive=1; done
    [ $alive = 0 ] && return 0; sleep 0.1
  done
  for p in "${pids[@]:-}"; do [ -n "$p" ] && kill -KILL -- "-$p" 2>/dev/null || true; done
}
trap cleanup EXIT
ARGS=(--params-file "$LOG_DIR/controller.yaml" --params-file "$LOG_DIR/params.yaml")
set +e
if [ $SEPARATE = 0 ]; then
  # one process: the recorder first, the plant last (it ends the run at duration_s)
  "$LIB/torsion_ros/lib/torsion_ros/container" recorder reference "${LAW}_controller" plant --ros-args "${ARGS[@]}" \
    >"$LOG_DIR/container.log" 2>&1
  rc=$?
  LOGS=("$LOG_DIR/container.log")
else
  setsid "$LIB/torsion_control/lib/torsion_control/recorder" --ros-args "${ARGS[@]}" >"$LOG_DIR/recorder.log" 2>&1 & pids+=($!)
  setsid "$LIB/torsion_control/lib/torsion_control/${LAW}_controller" --ros-args "${ARGS[@]}" \
    >"$LOG_DIR/controller.log" 2>&1 & pids+=($!)
  setsid "$LIB/torsion_control/lib/torsion_control/reference" --ros-args "${ARGS[@]}" >"$LOG_DIR/reference.log" 2>&1 & pids+=($!)
  # the plant (lockstep and realtime) starts once the others' State readers have matched it; a
  # free-running reference reads no State, so the plant is started once it is up
  for _ in $(seq 300); do grep -q "\[reference\]" "$LOG_DIR/reference.log" && break; sleep 0.1; done
  "$LIB/torsion_plant/lib/torsion_plant/plant" --ros-args "${ARGS[@]}" >"$LOG_DIR/plant.log" 2>&1
  rc=$?
  cleanup
  LOGS=("$LOG_DIR"/{plant,controller,reference,recorder}.log)
fi
set -e
trap - EXIT
echo "== $LAW on $PARAMS ($INPUT input), $MODE, period $PERIOD s, $REF reference, $DURATION s;" \
  "$([ $SEPARATE = 1 ] && echo "separate processes" || echo composed), ROS_DOMAIN_ID ${ROS_DOMAIN_ID:-0}; logs and bag in $LOG_DIR"
grep -h -E "duration reached|FAULT|\[ERROR\]|\[FATAL\]" "${LOGS[@]}" | tail -n 5 || true
if [ -f "$LOG_DIR/bag/metadata.yaml" ]; then
  python - "$LOG_DIR/bag" "$REF" "$AMP" || rc=$(( rc ? rc : 3 ))
fi <<'PY'
import math
import sys

import numpy as np

from torsion.bag import field_arrays, read_messages

bag, ref_kind, amp = sys.argv[1], sys.argv[2], float(sys.argv[3])
st = field_arrays(bag, "/state", ["sample_index", "position[0]", "rejected_commands", "saturated_commands"])
if st["sample_index"].size == 0:
    print("result: no State recorded"); sys.exit(1)
th = np.asarray(st["position[0]"], float)
status = [m.message for m in read_messages(bag, "/controller_status")]
err = np.array([s.error for s in status if math.isfinite(s.error)])
tail = err[-max(1, len(err) // 10):] if err.size else err
faults = sorted({s.reason for s in status if s.state == 2})
line = [f"result: {th.size} samples"]
line.append(f"settled error {np.mean(np.abs(tail)):.3g} rad (mean |error| over the last 10 % of the run)"
            if tail.size else "settled error: no controller status recorded")
peak = float(th[np.argmax(np.abs(th))])
if ref_kind == "step" and amp:
    line.append(f"peak th_a {peak:.4g} rad (overshoot {100.0 * (abs(peak) / abs(amp) - 1.0):+.1f} % of the {amp:g} rad step)")
else:
    line.append(f"peak th_a {peak:.4g} rad, peak |error| {np.max(np.abs(err)):.3g} rad" if err.size else f"peak th_a {peak:.4g} rad")
line.append(f"faults: {'; '.join(faults)}" if faults else "faults: none")
line.append(f"commands rejected {int(st['rejected_commands'][-1])}, saturated {int(st['saturated_commands'][-1])}")
print("; ".join(line))
sys.exit(3 if faults else 0)
PY
exit $rc

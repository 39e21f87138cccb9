#!/usr/bin/env bash
# Plant + one controller (+ a reference publisher), each a separate process, no launch files.
#
#   scripts/closed_loop.sh LAW [options] [-p key:=value ...]
#     LAW                 p | notch | lowpass | re | smc | modal
#     --mode M            lockstep (default) | realtime
#     --ref R             step (default) | sine
#     --amplitude A       rad (default 0.01)      --w W   sine rad/s (default 20)
#     --duration S        simulated seconds (default 2)
#     --period S          control period, s (default: 1e-3; smc 1e-4; re 2e-6)
#     --params NAME       plant parameter set (default: the controller file's)
#     --input I           plant input (default: torque; voltage for re and for -p mode:=voltage)
#     -p key:=value       controller parameter override (repeatable), e.g. -p kp:=10.0
#   Logs go to $LOG_DIR (default a new /tmp/closed_loop.XXXX); the plant's and the
#   controller's last lines are printed at the end. Exit status: the plant's.
#   ROS_DOMAIN_ID: yours if set; otherwise a free one in 150..229 is claimed (flock on
#   /tmp/torsion-ros-domain-N.lock, as the test suite does) so runs never cross-talk.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[ $# -ge 1 ] || { sed -n '2,16p' "$0"; exit 2; }
LAW=$1; shift
case $LAW in p|notch|lowpass|re|smc|modal) ;; *) echo "unknown law $LAW" >&2; exit 2;; esac
MODE=lockstep REF=step AMP=0.01 W=20 DURATION=2 PERIOD="" PARAMS="" INPUT="" OVR=()
while [ $# -gt 0 ]; do
  case $1 in
    --mode) MODE=$2; shift 2;; --ref) REF=$2; shift 2;; --amplitude) AMP=$2; shift 2;;
    --w) W=$2; shift 2;; --duration) DURATION=$2; shift 2;; --period) PERIOD=$2; shift 2;;
    --params) PARAMS=$2; shift 2;; --input) INPUT=$2; shift 2;;
    -p) OVR+=(-p "$2"); shift 2;;
    *) echo "unknown option $1" >&2; exit 2;;
  esac
done
flt() { if [[ $1 =~ ^-?[0-9]+$ ]]; then echo "$1.0"; else echo "$1"; fi; }
AMP=$(flt "$AMP"); W=$(flt "$W"); DURATION=$(flt "$DURATION")
case $MODE in lockstep|realtime) ;; *) echo "--mode must be lockstep or realtime" >&2; exit 2;; esac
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
PERIOD=$(flt "$PERIOD")
if [ -z "$INPUT" ]; then
  INPUT=torque
  [ "$LAW" = re ] && INPUT=voltage
  for o in "${OVR[@]:-}"; do [ "$o" = "mode:=voltage" ] && INPUT=voltage; done
fi
[ -n "$PARAMS" ] || PARAMS=$(python -c "import sys; from torsion.laws import read_node_yaml; print(read_node_yaml(sys.argv[1]).get('params', 'lofaro2008'))" "$CFG")
LOG_DIR=${LOG_DIR:-$(mktemp -d /tmp/closed_loop.XXXX)}
mkdir -p "$LOG_DIR"
LIB="$ROOT/install"
LOCK=true; [ "$MODE" = lockstep ] || LOCK=false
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
setsid "$LIB/torsion_control/lib/torsion_control/${LAW}_controller" --ros-args --params-file "$CFG" \
  -p "reference_lockstep:=$LOCK" -p use_sim_time:=true "${OVR[@]}" >"$LOG_DIR/controller.log" 2>&1 & pids+=($!)
setsid "$LIB/torsion_control/lib/torsion_control/reference" --ros-args -p "kind:=$REF" -p "amplitude:=$AMP" \
  -p "w_rad_s:=$W" -p "lockstep:=$LOCK" -p use_sim_time:=true >"$LOG_DIR/reference.log" 2>&1 & pids+=($!)
set +e
"$LIB/torsion_plant/lib/torsion_plant/plant" --ros-args -p "params:=$PARAMS" -p "input:=$INPUT" -p "mode:=$MODE" \
  -p "control_period_s:=$PERIOD" -p "duration_s:=$DURATION" >"$LOG_DIR/plant.log" 2>&1
rc=$?
set -e
cleanup; trap - EXIT
echo "== $LAW on $PARAMS ($INPUT input), $MODE, period $PERIOD s, $REF reference, $DURATION s;" \
  "ROS_DOMAIN_ID ${ROS_DOMAIN_ID:-0}; logs in $LOG_DIR"
tail -n 3 "$LOG_DIR/plant.log"; grep -E "FAULT|ERROR" "$LOG_DIR/controller.log" | tail -n 3 || true
exit $rc

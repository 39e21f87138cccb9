#!/usr/bin/env bash
# README command 1, the bench's main job: set the workspace up (idempotent), then sweep the
# lofaro2008 plant in lockstep through the real node graph, record each run as a bag and
# write its Bode plot and report beside it:
#
#   bags/open_loop/   plant (torque) + analyzer answering each State (th_a/T, thesis Figure 6)
#   bags/re/          plant (voltage, dt 1e-4 s) + re_digital_controller + analyzer on the reference
#   bags/smc/         plant (torque, dt 1e-4 s) + smc_controller + analyzer on the reference
#
# each with the recorder node. By default a run's nodes are composed: one process (the
# torsion_ros container: recorder, analyzer, controller, plant, each with its own name, params
# section and topics, on one hot loop); --separate runs each node as its own process over DDS.
# Every run folder holds metadata.yaml + <run>_0.mcap (the bag), params.yaml and controller.yaml
# (the run's parameters, one section per node), bode.png/.svg/.csv/.json and report.md (torsion bode:
# recomputed offline from the raw signals, compared with the ZOH model and with the analyzer's
# online points), analyzer.json (online result) and the nodes' log(s).
# Options: --quick (fewer points), --runs "open_loop smc" (a subset), --out DIR (default bags),
# --separate. ROS_DOMAIN_ID: yours if set, else a free one is claimed. Progress (point i of the planned n,
# frequency, ETA in wall seconds) is printed as it runs.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="$ROOT/bags"
RUNS="open_loop re smc"
QUICK=0
SEPARATE=0
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1 ;;
    --runs) RUNS="$2"; shift ;;
    --out) OUT="$(mkdir -p "$2" && cd "$2" && pwd)"; shift ;;
    --separate) SEPARATE=1 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "bench.sh: unknown option $1 (--help)" >&2; exit 2 ;;
  esac
  shift
done
T0=$(date +%s)
echo "[bench] setting up the workspace (scripts/setup.sh; a no-op when nothing changed)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
. "$ROOT/scripts/_activate.sh"
cd "$ROOT"
mkdir -p "$OUT"

# The user's ROS_DOMAIN_ID if set; otherwise one of our own (as tests/conftest.py claims one):
# flock'ed file per id, held while this script runs.
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  for i in $(shuf -i 101-200); do
    exec {DOMFD}>"/tmp/torsion-ros-domain-$i.lock"
    if flock -n "$DOMFD"; then export ROS_DOMAIN_ID=$i; break; fi
    exec {DOMFD}>&-
  done
fi
echo "[bench] ROS_DOMAIN_ID=$ROS_DOMAIN_ID, runs: $RUNS, $([ $SEPARATE = 1 ] && echo "separate processes" || echo composed), output under $OUT"

LIB="$ROOT/install"
PLANT="$LIB/torsion_plant/lib/torsion_plant/plant"
CTRL="$LIB/torsion_control/lib/torsion_control"
CONTAINER="$LIB/torsion_ros/lib/torsion_ros/container"
CONFIG="$LIB/torsion_control/share/torsion_control/config"
TOPICS="state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,excitation:torsion_msgs/msg/Excitation"
TOPICS="$TOPICS,reference:torsion_msgs/msg/Reference,frequency_point:torsion_msgs/msg/FrequencyPoint"
TOPICS="$TOPICS,frequency_response:torsion_msgs/msg/FrequencyResponse,sweep_progress:torsion_msgs/msg/SweepProgress"
TOPICS="$TOPICS,controller_status:torsion_msgs/msg/ControllerStatus"

PIDS=()
stop_all() {
  for p in "${PIDS[@]}"; do kill -INT "$p" 2>/dev/null || true; done
  for p in "${PIDS[@]}"; do
    for _ in $(seq 300); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done   # a recorder closes its bag (seen > 15 s at load 19)
    kill -KILL "$p" 2>/dev/null || true
    wait "$p" 2>/dev/null || true
  done
  PIDS=()
}
trap 'stop_all' EXIT

# section NODE "-p k:=v -p k:=v ...": a params-file section (the -p values as YAML, as rcl reads them)
section() {  # a later -p of the same key wins, as on a command line
  local node=$1 prev="" a k; shift
  local -A val=(); local order=()
  # shellcheck disable=SC2068
  for a in $@; do
    if [ "$prev" = -p ]; then k=${a%%:=*}; [ -n "${val[$k]+x}" ] || order+=("$k"); val[$k]=${a#*:=}; fi
    prev=$a
  done
  printf '%s:\n  ros__parameters:\n' "$node"
  for k in "${order[@]}"; do printf '    %s: %s\n' "$k" "${val[$k]}"; done
}

# law_section NODE FILE: a controller file's parameters (whatever its section is called: a /**
# section would reach every node of the container) as NODE's own section
law_section() {
  python -c "import sys, yaml; from torsion.laws import read_node_yaml; print(yaml.safe_dump({sys.argv[1]: {'ros__parameters': read_node_yaml(sys.argv[2])}}), end='')" "$1" "$2"
}

# progress lines of the analyzer, as they come
progress() {
  grep --line-buffered -E "\[analyzer\].*(settling|refining|measuring|sweep (complete|aborted))|FATAL|ERROR" \
    | sed -u -E 's/^\[[A-Z]+\] \[[0-9.]+\] \[analyzer\]: /  /'
}

# run_sweep NAME TITLE "PLANT -p ARGS" "CONTROLLER EXE|-" "CONTROLLER CONFIG|-" "CONTROLLER -p ARGS" "ANALYZER -p ARGS" [LAW_YAML]
run_sweep() {
  local name=$1 title=$2 plant_args=$3 ctrl=$4 ctrl_cfg=$5 ctrl_args=$6 an_args=$7 law=${8:-}
  local dir="$OUT/$name" logs="$OUT/.logs-$name"
  rm -rf "$dir" "$logs"; mkdir -p "$logs"
  local t0; t0=$(date +%s)
  echo "[bench] === $name: $title"
  local an_common="-p result_file:=$logs/analyzer.json -p wait_subscribers:=1"
  local plant_common="-p joint_states_every:=0"
  local rc
  if [ $SEPARATE = 0 ]; then
    # one process: recorder first (it misses nothing), the plant last; one params file, a section per node
    local nodes="recorder analyzer" files=()
    if [ "$ctrl" != - ] && [ "$ctrl_cfg" != - ]; then
      law_section "$ctrl" "$ctrl_cfg" > "$logs/controller.yaml"; files=(--params-file "$logs/controller.yaml")
    fi
    { section recorder "-p bag:=$dir -p topics:=$TOPICS"
      section analyzer "$an_common -p start_delay_s:=0.2 $an_args"
      section plant "$plant_common -p wait_for_subscribers:=$([ "$ctrl" = - ] && echo 2 || echo 3) $plant_args"
      [ "$ctrl" = - ] || section "$ctrl" "$ctrl_args"; } > "$logs/params.yaml"
    [ "$ctrl" = - ] || nodes="$nodes $ctrl"
    # $! is the container itself (its output through a process substitution), so a stop signals it
    # shellcheck disable=SC2086
    "$CONTAINER" $nodes plant --stats --ros-args "${files[@]}" --params-file "$logs/params.yaml" \
      > >(tee "$logs/container.log" | progress) 2>&1 &
    local cpid=$!
    PIDS+=($cpid)
    set +e; wait "$cpid"; rc=$?; set -e
  else
    "$CTRL/recorder" --ros-args -p bag:="$dir" -p topics:="$TOPICS" >"$logs/recorder.log" 2>&1 &
    PIDS+=($!)
    sleep 1.5
    # analyzer first: it starts only once the recorder listens to its topics (wait_subscribers)
    # shellcheck disable=SC2086
    "$CTRL/analyzer" --ros-args $an_common -p start_delay_s:=1.0 $an_args > >(tee "$logs/analyzer.log" | progress) 2>&1 &
    local apid=$!
    PIDS+=($apid)
    for _ in $(seq 200); do grep -q "base grid" "$logs/analyzer.log" 2>/dev/null && break; sleep 0.1; done
    if [ "$ctrl" != "-" ]; then
      local cargs=(--ros-args)
      if [ "$ctrl_cfg" != - ]; then law_section "$ctrl" "$ctrl_cfg" > "$logs/controller.yaml"; cargs+=(--params-file "$logs/controller.yaml"); fi
      # shellcheck disable=SC2086
      "$CTRL/$ctrl" "${cargs[@]}" $ctrl_args >"$logs/controller.log" 2>&1 &
      PIDS+=($!)
      # the plant last, once the controller is up (its reference subscription exists)
      for _ in $(seq 100); do grep -q "reference_lockstep" "$logs/controller.log" 2>/dev/null && break; sleep 0.1; done
      sleep 0.5
    fi
    # shellcheck disable=SC2086
    "$PLANT" --ros-args $plant_common $plant_args >"$logs/plant.log" 2>&1 &
    PIDS+=($!)
    set +e; wait "$apid"; rc=$?; set -e
  fi
  stop_all
  if [ "$rc" != 0 ] || [ ! -f "$dir/metadata.yaml" ]; then
    echo "[bench] $name FAILED (exit $rc); logs in $logs" >&2
    tail -n 5 "$logs"/*.log >&2 || true
    return 1
  fi
  mv "$logs"/* "$dir/" && rmdir "$logs"
  echo "[bench] $name: swept in $(( $(date +%s) - t0 )) s; recomputing offline from the bag"
  torsion bode "$dir" --model lofaro2008 ${law:+--law "$law"} --online "$dir/analyzer.json" --title "$title" --out "$dir" | sed 's/^/  /'
}

if [ $QUICK = 1 ]; then PPD=6; REFINE=false; else PPD=20; REFINE=true; fi
# A closed loop's response has no peak or dip for the analyzer's refinement to find, so the closed-loop
# runs measure the band grid plus points within +-7 % of the plant's w_ar and w_r (the TR band):
# tr_grid W_MIN W_MAX PPD -> comma-separated rad/s
tr_grid() {
  python - "$@" <<'PY'
import sys

import numpy as np

from torsion.model import ChainModel
from torsion.params import load

lo, hi, ppd = (float(x) for x in sys.argv[1:4])
m = ChainModel(load("lofaro2008"))
grid = np.geomspace(lo, hi, int(round(np.log10(hi / lo) * ppd)) + 1)
tr = [w * f for w in (m.w_ar_rad_s, m.w_r_rad_s) for f in ((1.0,) if ppd < 10 else (0.93, 0.965, 1.0, 1.035, 1.07))]
print(",".join(f"{w:.6g}" for w in sorted(set(np.round(np.concatenate([grid, tr]), 6)))))
PY
}
FAILED=0
for run in $RUNS; do
  case $run in
    open_loop)
      run_sweep open_loop "lofaro2008 open loop th_a/T (thesis Figure 6), lockstep, dt 1 ms" \
        "-p params:=lofaro2008 -p input:=torque -p control_period_s:=0.001" - - "" \
        "-p injection:=plant_input -p input:=torque -p control_period_s:=0.001 -p w_min_rad_s:=20.0 \
         -p w_max_rad_s:=1000.0 -p points_per_decade:=$PPD.0 -p amplitude:=0.05 -p settle_s:=0.4 \
         -p refine:=$REFINE -p loop_w_rad_s:=20.0" || FAILED=1 ;;
    re)
      # Digital RE (torsion.laws.re_digital): the continuous RE's closed-loop poles matched at the
      # loop's own 0.1 ms period (the continuous law itself is stable sampled only at ~2 us).
      # Its equalized th_a/v_in falls monotonically (-20 dB/dec): no extremum for the refinement
      # to find, so the grid alone carries the 40+ points.
      run_sweep re "lofaro2008 + digital resonance equalization (thesis Figure 30), lockstep, dt 0.1 ms" \
        "-p params:=lofaro2008 -p input:=voltage -p control_period_s:=0.0001" re_digital_controller \
        "$CONFIG/re_digital.yaml" "-p reference_lockstep:=true" \
        "-p injection:=reference -p control_period_s:=0.0001 -p w_min_rad_s:=20.0 -p w_max_rad_s:=1000.0 \
         -p points_per_decade:=$(( PPD * 6 / 5 )).0 -p amplitude:=0.01 -p settle_periods:=2.0 -p settle_s:=0.05 \
         -p measure_periods:=3 -p refine:=$REFINE -p output_limit:=100.0" \
        "$ROOT/torsion_control/config/re_digital.yaml" || FAILED=1 ;;
    smc)
      run_sweep smc "lofaro2008 + sliding-mode control eta 0.3 lambda 30000 (thesis Figure 35), lockstep, dt 0.1 ms" \
        "-p params:=lofaro2008 -p input:=torque -p control_period_s:=0.0001" smc_controller "$CONFIG/smc.yaml" \
        "-p reference_lockstep:=true" \
        "-p injection:=reference -p control_period_s:=0.0001 -p frequencies_rad_s:=$(tr_grid 20 1000 $PPD) \
         -p amplitude:=0.01 -p settle_periods:=2.0 -p settle_s:=0.02 \
         -p settle_tol:=0.005 -p max_settle_s:=1.0 -p measure_periods:=3 -p refine:=false -p output_limit:=100.0" "$ROOT/torsion_control/config/smc.yaml" || FAILED=1 ;;
    *) echo "[bench] unknown run $run" >&2; FAILED=1 ;;
  esac
done
echo "[bench] done in $(( $(date +%s) - T0 )) s. Results:"
for run in $RUNS; do
  [ -f "$OUT/$run/report.md" ] && echo "  $OUT/$run/  (bag metadata.yaml + ${run}_0.mcap, bode.png, bode.json, report.md)"
done
exit $FAILED

#!/usr/bin/env bash
# README command 1, the bench's main job: set the workspace up (idempotent), then hand the shipped
# run files to `torsion sweep`, which sweeps the lofaro2008 plant in lockstep through the real node
# graph, records each run as a bag and writes its Bode plot and report beside it:
#
#   runs/open_loop.yaml -> bags/open_loop/   plant (torque) + analyzer answering each State (th_a/T, thesis Figure 6)
#   runs/re.yaml        -> bags/re/          plant (voltage, dt 1e-4 s) + re_digital_controller + analyzer on the reference
#   runs/smc.yaml       -> bags/smc/         plant (torque, dt 1e-4 s) + smc_controller + analyzer on the reference
#
# each with the recorder node. The runs are independent: they run as parallel processes, one per
# core (--jobs N), each on a ROS domain of its own; each folder is what a run of its own writes. By
# default a run's nodes are composed: one process (the torsion_ros container: recorder, analyzer,
# controller, plant, each with its own name, params section and topics, on one hot loop); --separate
# runs each node as its own process over DDS. Every run folder holds metadata.yaml + <run>_0.mcap
# (the bag), params.yaml (the run's parameters, one section per node) and controller.yaml,
# bode.png/.svg/.csv/.json and report.md (recomputed offline from the raw signals, compared with the
# predicted loop and the loop without the remedy, and with the analyzer's online points),
# analyzer.json (online result), run.json and the nodes' log(s).
# Options: --quick (fewer points), --runs "open_loop smc" (a subset), --out DIR (default bags),
# --separate, --jobs N. ROS_DOMAIN_ID: yours if set (the runs then go one after another on it), else
# each run claims a free one. Progress (point i of the planned n, frequency, ETA in wall seconds) is
# printed as it runs, each line led by its run's name.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="$ROOT/bags"
RUNS="open_loop re smc"
ARGS=()
JOBS=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) ARGS+=(--quick) ;;
    --runs) RUNS="$2"; shift ;;
    --out) OUT="$(mkdir -p "$2" && cd "$2" && pwd)"; shift ;;
    --separate) ARGS+=(--separate) ;;
    --jobs) JOBS="$2"; shift ;;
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
FILES=()
for run in $RUNS; do
  [ -f "runs/$run.yaml" ] || { echo "[bench] unknown run $run (runs/*.yaml: $(cd runs && ls -- *.yaml | sed 's/\.yaml//' | tr '\n' ' '))" >&2; exit 2; }
  FILES+=("runs/$run.yaml")
done
if [ -n "${ROS_DOMAIN_ID:-}" ]; then
  JOBS=${JOBS:-1}; DOMAINS="ROS_DOMAIN_ID=$ROS_DOMAIN_ID (yours), the runs one after another"
else
  DOMAINS="ROS_DOMAIN_ID=one claimed per run (101..200), ${JOBS:-one per core} at a time"
fi
echo "[bench] $DOMAINS; runs: ${RUNS:-none}, output under $OUT"
FAILED=0
# torsion sweep's --out: the run's folder for one run file, their parent for several
DEST="$OUT"; [ ${#FILES[@]} = 1 ] && DEST="$OUT/$(basename "${FILES[0]}" .yaml)"
if [ ${#FILES[@]} -gt 0 ]; then
  torsion sweep "${FILES[@]}" --out "$DEST" --replace ${JOBS:+--jobs "$JOBS"} ${ARGS[@]+"${ARGS[@]}"} || FAILED=1
fi
echo "[bench] done in $(( $(date +%s) - T0 )) s. Results:"
for run in $RUNS; do
  [ -f "$OUT/$run/report.md" ] && echo "  $OUT/$run/  (bag metadata.yaml + ${run}_0.mcap, bode.png, bode.json, report.md)"
done
exit $FAILED

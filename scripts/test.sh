#!/usr/bin/env bash
# README command 2: set the workspace up (idempotent) and run the test suite.
#   ./scripts/test.sh            default suite (well under 15 min on 2 cores)
#   ./scripts/test.sh --long     also the long runs (marked `long`)
#   ./scripts/test.sh -k smc     extra arguments go to pytest
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
. "$ROOT/scripts/_activate.sh"
cd "$ROOT"
args=()
long=0
for a in "$@"; do
  if [ "$a" = "--long" ]; then long=1; else args+=("$a"); fi
done
[ $long = 1 ] || args=(-m "not long" "${args[@]}")
set +e
python -m pytest "${args[@]}"
rc=$?
set -e
if [ $rc = 5 ]; then
  echo "scripts/test.sh: pytest collected no tests: that is a failure" >&2
  exit 1
fi
exit $rc

#!/usr/bin/env bash
# README command 2: set the workspace up (idempotent) and run the test suite.
#   ./scripts/test.sh            default suite (7.5-10 min on 2 cores after set-up, README "Tests")
#   ./scripts/test.sh --long     also the long runs (marked `long`)
#   ./scripts/test.sh -k smc     extra arguments go to pytest
#   ./scripts/test.sh --no-lint  skip ruff + mypy (quick local runs; the default and CI run them)
#   ./scripts/test.sh --serial   one pytest process (default: TORSION_TEST_WORKERS=3 workers, pytest-xdist;
#                                every worker claims a ROS_DOMAIN_ID of its own, tests/conftest.py)
# Before pytest: ruff (lint + import order, ruff.toml) over the repository and mypy (strict,
# mypy.ini) on the core and the four node packages, with the ROS interface stubs that
# scripts/msg_stubs.py writes to typings/ from the installed message classes just before
# (under a second); a lint or type error fails the run.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
. "$ROOT/scripts/_activate.sh"
cd "$ROOT"
args=()
long=0
lint=1
workers="${TORSION_TEST_WORKERS:-3}"
for a in "$@"; do
  case "$a" in
    --long) long=1 ;;
    --no-lint) lint=0 ;;
    --serial) workers=0 ;;
    *) args+=("$a") ;;
  esac
done
if [ $lint = 1 ]; then
  echo "scripts/test.sh: ruff check (lint + import order, ruff.toml)" >&2
  if ! python -m ruff check --quiet .; then
    echo "scripts/test.sh: ruff found the lint errors above: that is a failure (ruff check --fix . sorts imports)" >&2
    exit 1
  fi
  echo "scripts/test.sh: mypy (strict on src/torsion and the node packages, mypy.ini)" >&2
  if ! python scripts/msg_stubs.py || ! python -m mypy; then
    echo "scripts/test.sh: mypy found the type errors above: that is a failure" >&2
    exit 1
  fi
fi
[ $long = 0 ] || export TORSION_FUZZ="${TORSION_FUZZ:-long}"  # the fuzz tests: random seeds, 50x the examples
if [ $long = 1 ]; then sel=""; else sel="not long"; fi
both() { if [ -n "$1" ]; then echo "($1) and ($2)"; else echo "$2"; fi; }
set +e
if [ "$workers" = 0 ]; then
  python -m pytest ${sel:+-m "$sel"} "${args[@]}"
  rc=$?
  ran=$([ $rc = 5 ] && echo 0 || echo 1)
else
  # workers: most of a ROS test is one core's work in its node processes, so 3 workers keep both
  # cores busy; the tests marked `serial` (they time a real link against the wall clock) run
  # afterwards, alone on the machine
  python -m pytest -n "$workers" --dist worksteal -m "$(both "$sel" "not serial")" "${args[@]}"
  rc=$?
  python -m pytest -m "$(both "$sel" "serial")" "${args[@]}"
  rc2=$?
  ran=$([ $rc = 5 ] && [ $rc2 = 5 ] && echo 0 || echo 1)
  [ $rc = 5 ] && rc=0
  [ $rc2 = 5 ] && rc2=0
  [ $rc != 0 ] || rc=$rc2
fi
set -e
if [ "$ran" = 0 ]; then
  echo "scripts/test.sh: pytest collected no tests: that is a failure" >&2
  exit 1
fi
exit $rc

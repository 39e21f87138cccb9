# Source me: `. scripts/env.sh` gives this shell the bench workspace
# (venv python with rclpy, the `torsion` command, the installed nodes).
# Runs scripts/setup.sh first (in a child bash, a no-op when nothing changed).
_torsion_here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if bash "$_torsion_here/scripts/setup.sh"; then
  # shellcheck disable=SC1091
  . "$_torsion_here/scripts/_activate.sh"
else
  echo "scripts/env.sh: setup failed, workspace not activated" >&2
fi
unset _torsion_here

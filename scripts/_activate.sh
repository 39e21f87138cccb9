# Sourced (by env.sh, bench.sh, test.sh) after scripts/setup.sh has run:
# puts the venv, the colcon install and the bench's ROS settings on this shell.
TORSION_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export TORSION_ROOT
# shellcheck disable=SC1091
. "$TORSION_ROOT/.venv/bin/activate"
if [ "${ROS_DISTRO:-}" != "jazzy" ]; then
  export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
_torsion_nounset=0; case $- in *u*) _torsion_nounset=1; set +u;; esac
# shellcheck disable=SC1091
. "$TORSION_ROOT/install/local_setup.bash"
[ $_torsion_nounset = 1 ] && set -u; unset _torsion_nounset
# The bench's DDS settings: Fast DDS, discovery on this machine only.
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
# Synchronous publishing: an asynchronous writer drops bursts before sending them (measured, bag issue).
export RMW_FASTRTPS_PUBLICATION_MODE=${RMW_FASTRTPS_PUBLICATION_MODE:-SYNCHRONOUS}
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
# LOCALHOST with Fast DDS: the sockets too. rmw_fastrtps still binds every interface for LOCALHOST,
# so the bench's profile carries it out (UDP on 127.0.0.1 only + shared memory, no multicast) and
# rmw is told to leave the profile alone (SYSTEM_DEFAULT). A profile file of your own is kept.
# tests/conftest.py makes the same choice; scripts/fastdds_localhost.xml says why each setting.
if [ "$ROS_AUTOMATIC_DISCOVERY_RANGE" = LOCALHOST ] && [ "$RMW_IMPLEMENTATION" = rmw_fastrtps_cpp ] \
   && [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}${FASTDDS_DEFAULT_PROFILES_FILE:-}" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$TORSION_ROOT/scripts/fastdds_localhost.xml"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
fi

"""``python -m torsion.rig.emulator``: the emulator command (:mod:`torsion.rig.emulator.cli`)."""
import sys

from torsion.rig.emulator.cli import main

if __name__ == "__main__":  # also imported by module walkers (the ROS-free import test)
    sys.exit(main())

"""The executables' entry (setup.py ``console_scripts``): ``_main:<module>`` installs the stop
handlers, then imports ``<module>`` and runs its ``main()`` (torsion_ros.stop says why)."""
from torsion_ros.stop import entries

__getattr__ = entries(__package__)

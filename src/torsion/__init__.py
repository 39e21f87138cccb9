"""torsion bench core: ROS-free models, control laws, estimators, bag I/O and CLI.

Subpackages and modules (each importable without rclpy):

- ``torsion.params``  parameter files (YAML with a ``units`` key), built-in sets
- ``torsion.checks``  the one check of a number entering the core (files, gains, plans)
- ``torsion.model``   the m-inertia chain with optional DC-motor electrics
- ``torsion.laws``    control laws (P, notch, low-pass, RE, SMC, modal)
- ``torsion.fr``      frequency-response estimators and sweep plans
- ``torsion.bag``     rosbag2/MCAP writing, reading, repair
- ``torsion.rig``     AD4-B and MVP 2001 serial protocols, the rig driver and the rig emulator
- ``torsion.cli``     the ``torsion`` command

Angular frequencies are rad/s everywhere; time is seconds (``_s``) or integer
nanoseconds (``_ns``), and the unit is in the name.
"""

__version__ = "0.1.0"

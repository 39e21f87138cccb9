"""Host side of the rig: a pipelined poll/command cycle over three serial ports (ROS-free).

    from torsion.rig.driver import DriverConfig, RigDriver

    drv = RigDriver(DriverConfig(motor_port=..., load_port=..., drive_port=...), on_sample, on_event)
    drv.start()                              # two threads: encoder cycle, drive worker
    drv.command(MODE_DUTY, 0.2, sample.index)  # '' if applied, else why not (thread-safe, no I/O)
    drv.health()                             # per port and for the loop: level, message, counters
    drv.stop()                               # W 0 and DI first when the drive is reachable

One idea a module:

- :mod:`.config`: :class:`DriverConfig`, its checks and the link budget (``link_limit_hz``, timeouts);
- :mod:`.gate`: :class:`~.gate.RigGate`, which duty the drive should have (gate, watchdog, fault epochs);
- :mod:`.encoders`: the encoder cycle (both AD4-B at once, pipelined; sample time, unwrapping, rates);
- :mod:`.drive`: the drive worker (``W`` at once, ``ST`` polled, the safety sequence);
- :mod:`.core`: :class:`RigDriver`, which owns the ports, the lock and the threads, and turns port
  losses into faults and diagnostics;
- :mod:`.samples`: :class:`RigSample` and :class:`DriverCounters`, what it reports.

Angles: see :mod:`torsion.rig.encoder` (position[0] is the actuator angle at the
gearbox output: motor counts / (4 * 1024 * 6.75) turns). The ROS node is
``torsion_rig_driver/driver.py``; the behaviour is described in
torsion_rig_driver/README.md.
"""
from torsion.rig.driver.config import DriverConfig
from torsion.rig.driver.core import RigDriver
from torsion.rig.driver.gate import MODE_DUTY
from torsion.rig.driver.samples import DriverCounters, RigSample

__all__ = ["DriverConfig", "RigDriver", "RigSample", "DriverCounters", "MODE_DUTY"]

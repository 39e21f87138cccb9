"""The physical rig's serial devices, ROS-free (docs/rig-protocols.md).

- :mod:`torsion.rig.ad4`: US Digital AD4-B encoder reader protocol (binary).
- :mod:`torsion.rig.mvp`: MicroMo MVP 2001 drive protocol (ASCII).
- :mod:`torsion.rig.frames`: the ``decode(buffer) -> (bytes_used, frame or None)``
  convention, :class:`~torsion.rig.frames.Junk` and a counting stream decoder.
- :mod:`torsion.rig.encoder`: encoder geometry (the gearbox convention), 24-bit
  unwrapping, velocity/acceleration estimation.
- :mod:`torsion.rig.devices`: the device-side AD4-B and MVP 2001 and the plant behind them.
- :mod:`torsion.rig.emulator` (package): the whole rig on pseudo-terminals, backed by
  the chain model with duty input (config, pty port, event loop, child-process
  harness, the ``emulator`` command).
- :mod:`torsion.rig.link`: one host-side serial port (pyserial): open with backoff,
  request/reply, loss detection.
- :mod:`torsion.rig.driver` (package): the host side: options and link budget,
  command gate and watchdog, the encoder cycle thread, the drive thread, and
  ``RigDriver`` that owns ports, faults and diagnostics.
"""

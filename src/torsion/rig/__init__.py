"""The physical rig's serial devices, ROS-free (docs/rig-protocols.md).

- :mod:`torsion.rig.ad4`: US Digital AD4-B encoder reader protocol (binary).
- :mod:`torsion.rig.mvp`: MicroMo MVP 2001 drive protocol (ASCII).
- :mod:`torsion.rig.frames`: the ``decode(buffer) -> (bytes_used, frame or None)``
  convention, :class:`~torsion.rig.frames.Junk` and a counting stream decoder.
- :mod:`torsion.rig.encoder`: encoder geometry (the gearbox convention), 24-bit
  unwrapping, velocity/acceleration estimation.
- :mod:`torsion.rig.emulator`: device-side emulation of the whole rig on
  pseudo-terminals, backed by the chain model with duty input.
- :mod:`torsion.rig.link` / :mod:`torsion.rig.driver`: host side: one worker
  thread per serial port, the pipelined poll/command cycle, watchdog, faults.
"""

"""The whole rig on pseudo-terminals: two AD4-B readers and one MVP 2001 (docs/rig-protocols.md).

One pty per device; the device end is the master, the host opens the slave
through a stable symlink in the emulator's folder (``motor_encoder``,
``load_encoder``, ``drive``), as udev's ``/dev/serial/by-id`` links do, so a
port that vanishes and comes back (a new pty) is found again by the same path.
A JSON file (``--ports-json``) lists the paths for scripts and tests.

Timing (a single event loop, absolute schedule on ``time.monotonic``):

- a request byte read from the host is taken to finish arriving one byte
  time (10 bits / baud, 8N1) after the previous one;
- a complete request is executed ``turnaround_s`` after its last byte (the
  AD4-B latches its counter when the command byte has arrived);
- reply bytes leave one byte time apart, after the line is free.

The host's configured baud is read from the pty (termios); with
``strict_baud`` a mismatch garbles every byte, as a real UART would.

Faults: random rates per port, and commands on a control socket
(``<dir>/control``, JSON datagrams; the list in :mod:`.core`; send them with
:func:`send_fault`); ``--trace FILE`` logs every drive request executed.

One idea a module: :mod:`.config` (:class:`EmulatorConfig`), :mod:`.pty_port`
(one device's pty: pacing, faults, the symlink), :mod:`.core`
(:class:`RigEmulator`: plant, devices, event loop, control socket),
:mod:`.process` (:class:`EmulatorProcess`: the emulator in a child process
for the bench, scripts and tests; :func:`send_fault`), :mod:`.cli` (the
``emulator`` command; ``python -m torsion.rig.emulator``).
"""
from torsion.rig.emulator.config import PORT_NAMES, EmulatorConfig
from torsion.rig.emulator.core import RigEmulator
from torsion.rig.emulator.process import EmulatorProcess, send_fault

__all__ = ["EmulatorConfig", "PORT_NAMES", "RigEmulator", "EmulatorProcess", "send_fault"]

"""Errors of the rig layer (protocols, emulator, serial links).

Each subclasses a builtin as well as :class:`torsion.errors.TorsionError`, so
callers may catch either.
"""
from torsion.errors import TorsionError


class RigError(TorsionError):
    """Base of every error the rig layer raises on purpose."""


class ProtocolError(RigError, ValueError):
    """A frame cannot be encoded (bad argument) or a reply makes no sense."""


class RigConfigError(RigError, ValueError):
    """An emulator or driver option is invalid; the message names it."""


class LinkError(RigError, OSError):
    """A serial port could not be opened, vanished, or stopped answering."""


class ReplyTimeout(LinkError, TimeoutError):
    """A device did not complete its reply within the allowed time."""


__all__ = ["RigError", "ProtocolError", "RigConfigError", "LinkError", "ReplyTimeout"]

"""Errors of the core. Each subclasses a builtin so callers may catch either."""


class TorsionError(Exception):
    """Base of every error the core raises on purpose."""


class ParameterError(TorsionError, ValueError):
    """A parameter file or value is wrong; the message names the key."""


class ModelError(TorsionError, ValueError):
    """A model cannot be built or asked for what was asked."""


class LawError(TorsionError, ValueError):
    """A control law got an invalid gain, period or input."""


class UsageError(TorsionError, ValueError):
    """A command-line argument is wrong (the message names it), or an output cannot be written there."""

"""Errors of the frequency-response core; each subclasses a builtin."""
from torsion.errors import TorsionError


class PlanError(TorsionError, ValueError):
    """A sweep plan is invalid; the message names the field and the value."""


class EstimateError(TorsionError, ValueError):
    """Signals cannot be turned into a frequency-response estimate."""


class SweepStateError(TorsionError, RuntimeError):
    """The sweep state machine was driven out of order (e.g. a skipped sample)."""


__all__ = ["PlanError", "EstimateError", "SweepStateError"]

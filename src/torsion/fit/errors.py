"""Errors of the fit; each subclasses a builtin so callers may catch either."""
from torsion.errors import TorsionError


class FitError(TorsionError, ValueError):
    """The data cannot be fitted as asked; the message names what is missing or wrong."""


__all__ = ["FitError"]

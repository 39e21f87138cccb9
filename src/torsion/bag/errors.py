"""Errors of the bag subpackage. Each subclasses a builtin so callers may catch either."""
from __future__ import annotations

from torsion.errors import TorsionError


class BagError(TorsionError):
    """Base of every error the bag code raises on purpose."""


class BagFormatError(BagError, ValueError):
    """A bag or MCAP file is not what it should be (names the file and what is wrong)."""


class BagTruncatedError(BagFormatError):
    """An MCAP file ends early (a killed recorder): ``torsion bag repair`` rebuilds it."""


class BagMetadataError(BagFormatError):
    """metadata.yaml is missing, unreadable, of another version, or lacks a key."""


class BagWriteError(BagError, OSError):
    """Writing failed (disk full, file size limit, I/O error); what was written before is kept."""


class BagTypeError(BagError, LookupError):
    """A message type's definition cannot be found, or a topic/type is unknown to the writer."""


__all__ = ["BagError", "BagFormatError", "BagTruncatedError", "BagMetadataError", "BagWriteError",
           "BagTypeError"]

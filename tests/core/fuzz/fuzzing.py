"""Hypothesis profiles of the fuzz tests (imported by every fuzz module): a fixed seed and few examples by default, many with TORSION_FUZZ=long.

- ``ci`` (default): ``derandomize=True`` (the same examples on every run, no example database), at most
  ``max_examples`` per test as the test's ``settings`` say (the defaults below), no deadline (a loaded
  machine must not turn slowness into a failure; a hang is caught by pytest-timeout).
- ``long`` (``TORSION_FUZZ=long``, which ``./scripts/test.sh --long`` sets): random seeds, 50x the examples.
"""
from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

_COMMON = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", derandomize=True, print_blob=True, **_COMMON)
settings.register_profile("long", derandomize=False, print_blob=True, **_COMMON)
PROFILE = os.environ.get("TORSION_FUZZ", "ci")
settings.load_profile(PROFILE if PROFILE in ("ci", "long") else "ci")


def examples(n: int) -> int:
    """Examples of one test: ``n`` in the default run, 50 ``n`` in the long one."""
    return n * 50 if PROFILE == "long" else n

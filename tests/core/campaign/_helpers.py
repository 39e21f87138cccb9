"""Shared by the campaign tests: a small fast spec and table comparison."""
from __future__ import annotations

import math

SMALL = """
campaign: small
seed: 7
params: lofaro2008
samples: 3
parameters:
  inertias[1]:           {distribution: uniform, low: -20, high: 20, unit: "%"}
  couplers[0].stiffness: {distribution: uniform, low: -20, high: 20, unit: "%"}
laws:
  - law: notch
    dt_s: 1.0e-3
    gains: {kp: 0.3, kd: [0.003, 0.01]}
  - law: lowpass
    dt_s: 1.0e-3
    gains: {kp: 0.3, kd: 0.003}
figures:
  step: {max_duration_s: 5.0}
"""


def results(rows, drop=("compute_s", "worker", "run")):
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


def same(a, b, rel=1e-12):
    """Rows equal, floats to ``rel`` (nan/None as equal)."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            x, y = ra[k], rb[k]
            if isinstance(x, float) and isinstance(y, float):
                if math.isinf(x) or math.isinf(y):
                    assert x == y, (ra["member"], k, x, y)
                else:
                    assert abs(x - y) <= rel * max(abs(x), abs(y), 1e-300), (ra["member"], k, x, y)
            else:
                assert x == y, (ra["member"], k, x, y)

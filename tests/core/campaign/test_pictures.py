"""The maps' stable/unstable boundary estimate: the kernel-averaged stable share crosses 0.5
within about one member spacing of the true boundary."""
from __future__ import annotations

import numpy as np

from torsion.campaign.pictures import _stable_share


def test_boundary_estimate_is_near_the_true_boundary():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0, 1, 200), rng.uniform(0, 10, 200)        # axes of different scales
    st = x + y / 10 < 1.0                                          # stable below the diagonal
    gx, gy, z = _stable_share(x, y, st, ~st)
    inner = (gx > 0.15) & (gx < 0.85) & np.isfinite(z)
    near = np.abs(gx + gy / 10 - 1.0)
    spacing = 1 / np.sqrt(200)
    assert np.all(z[inner & (gx + gy / 10 < 1.0 - 2 * spacing)] > 0.5)
    assert np.all(z[inner & (gx + gy / 10 > 1.0 + 2 * spacing)] < 0.5)
    assert np.any(inner & (near < 0.5 * spacing) & (np.abs(z - 0.5) < 0.2))

"""The campaign's ETA: per law, from each law's mean compute time, over the workers; a law with no
finished member yet is named and counted at the others' mean (a lower bound)."""
from __future__ import annotations

import io

import pytest

from torsion.campaign.execute import Progress


def test_eta_is_per_law_and_says_which_laws_are_not_timed_yet():
    out = io.StringIO()
    pr = Progress(6, 0, every_s=0.0, stream=out, laws=["p", "p", "p", "smc", "smc", "smc"])
    pr.workers = 2
    pr.update(True, "p", 0.5)
    eta, untimed = pr.eta_s()
    assert untimed == ["smc"] and eta == pytest.approx((2 * 0.5 + 3 * 0.5) / 2)
    assert "ETA >= 1 s (smc not timed yet)" in out.getvalue().splitlines()[-1]
    pr.update(True, "smc", 240.0)
    eta, untimed = pr.eta_s()
    assert untimed == [] and eta == pytest.approx((2 * 0.5 + 2 * 240.0) / 2)   # 4 min per SMC member
    assert out.getvalue().splitlines()[-1].endswith("ETA 240 s")
    pr.update(False, "smc", 250.0)
    assert pr.failed == 1 and pr.eta_s()[0] == pytest.approx((2 * 0.5 + 1 * 245.0) / 2)


def test_eta_without_law_times_falls_back_to_the_overall_rate():
    pr = Progress(4, 1, stream=io.StringIO())
    assert pr.eta_s() == (float("inf"), [])              # nothing done yet: no rate
    pr.update(True)
    eta, untimed = pr.eta_s()
    assert untimed == [] and eta > 0

"""Issue 18 item 4: the README's rig walkthrough, steps 1 and 2, end to end, as its code block says them.

The commands are read from the README (the walkthrough's ``sh`` block up to its step 3), so the recipe
lives in one place: ``torsion sweep runs/rig/{low,high}.yaml`` sweeps the emulated "unknown" rig
(torsion_rig_driver/config/unknown_rig.yaml: not lofaro2008's mechanics, damping to ground, a 70 rad/s
drive lag; the driver's own link latency) in two bands through the rig driver, the recorder writes the
bags, and ``torsion fit`` identifies both bags together, each with its own sample period. The fit is
told the motor electrics (the data sheet's) and nothing else. Floors (issue 18, at load 2-4): J_a, J_L
and K_c within 3 %, the drive pole within 10 %, w_ar and w_r within 1 % of the emulator's truth.

Marked long: two sweeps of ~30 s each through the real nodes and serial ptys (about 2 min with the
start-up and the fit at load ~3); the rig's timing depends on the machine's load (the host's stamp to
the emulator's latch: a gain loss exp(-w^2 s^2 / 2) and noise at w; at load > 8 the points above w_ar
lose their coherence and the fit leaves them out, then refuses or reports the parameters it cannot
determine). Run alone: ./scripts/test.sh --long -k fit_walkthrough.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.long, pytest.mark.serial, pytest.mark.timeout(900)]

from torsion.model import ChainModel  # noqa: E402
from torsion.params import load  # noqa: E402
from torsion_testing import ROOT, rig_walkthrough_lines  # noqa: E402

TRUTH = "torsion_rig_driver/config/unknown_rig.yaml"


def walkthrough_steps(out_dir: str) -> str:
    """The README's rig walkthrough block, steps 1 (sweep) and 2 (identify), its out/rig folder moved."""
    lines = rig_walkthrough_lines()
    stop = next(i for i, ln in enumerate(lines) if ln.startswith("# 3."))
    return "\n".join(lines[:stop]).replace("out/rig", out_dir)


def test_readme_rig_walkthrough_identifies_the_unknown_rig(tmp_path):
    script = walkthrough_steps(str(tmp_path))
    assert "torsion sweep" in script and "torsion fit" in script and f"--out {tmp_path}/fit" in script
    t0 = time.monotonic()
    # as a user types them: a sweep that ends early (the analyzer stops at a point above the Nyquist of the
    # period the rig achieved; torsion sweep exits 3) still leaves its bag, and the fit takes what was measured
    r = subprocess.run(["bash", "-c", ". scripts/env.sh >/dev/null\n" + script], cwd=ROOT,
                       capture_output=True, text=True, timeout=600, env={**os.environ}, start_new_session=True)
    wall_s = time.monotonic() - t0
    fit_json = tmp_path / "fit" / "fit.json"
    assert r.returncode == 0 and fit_json.is_file(), r.stdout[-4000:] + r.stderr[-3000:]
    doc = json.loads(fit_json.read_text())
    tp = load(ROOT / TRUTH)
    truth = ChainModel(tp)
    p = doc["params"]
    got = {"J_a": p["inertias"][0], "J_L": p["inertias"][1], "K_c": p["couplers"][0]["stiffness"],
           "pole": doc["drive_pole_rad_s"], "w_ar": doc["w_ar_rad_s"], "w_r": doc["w_r_rad_s"]}
    want = {"J_a": tp.inertias[0], "J_L": tp.inertias[1], "K_c": tp.stiffness[0], "pole": tp.motor.drive_pole_rad_s,
            "w_ar": truth.w_ar_rad_s, "w_r": truth.w_r_rad_s}
    floor = {"J_a": 0.03, "J_L": 0.03, "K_c": 0.03, "pole": 0.10, "w_ar": 0.01, "w_r": 0.01}
    load1 = os.getloadavg()[0]
    print(f"walkthrough {wall_s:.0f} s wall, load {load1:.1f}, {doc['points']} points fitted, "
          f"{len(doc['left_out'])} left out, dt {[s['dt_s'] for s in doc['sources']]} s, delay "
          f"{doc['delay_s'] * 1e3:.2f} ms, residual {doc['residual_gain_db_rms']:.2f} dB "
          f"{doc['residual_phase_deg_rms']:.1f} deg, not separated {[x['parameters'] for x in doc['not_separated']]}")
    for k in got:
        print(f"  {k:5s} fitted {got[k]:.6g} truth {want[k]:.6g} ({100 * (got[k] / want[k] - 1):+.2f} %, floor "
              f"{100 * floor[k]:g} %)")
    assert doc["converged"]
    bad = {k: f"{100 * (got[k] / want[k] - 1):+.2f} %" for k in got if not abs(got[k] / want[k] - 1) < floor[k]}
    assert not bad, f"outside the floors at load {load1:.1f}: {bad}"
    assert math.isfinite(doc["w_r_std_rad_s"])

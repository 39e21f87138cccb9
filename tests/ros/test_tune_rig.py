"""Issue 22: identify, tune for what the fit does not know, verify on the rig. The README's rig
walkthrough as its code block says it, steps 1 (two open-loop sweeps of the emulated unknown rig, not
lofaro2008), 2 (torsion fit), the tune line of step 3 (torsion tune notch --fit: the worst case over
plants drawn from the fit's covariance) and the tuned lines of step 4 (torsion sweep of the tuned PD +
notch at its reference through the rig driver; torsion bode against its prediction on the fitted
plant). Floor: every point the analyzer rates clean (coherence >= 0.99) within 0.5 dB / 5 deg of the
prediction, and at least half of the points clean.

Long and serial: three ~30 s sweeps on serial ptys in real time, the fit and the tuning (about 4 min
at load ~1); the emulated rig's timing depends on the machine's load (docs/fit.md). Run alone:
./scripts/test.sh --long -k tune_rig.
"""
from __future__ import annotations

import json
import os
import subprocess
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.long, pytest.mark.serial, pytest.mark.timeout(1500)]

from torsion_testing import ROOT, rig_walkthrough_lines  # noqa: E402


def walkthrough_tuned(out_dir: str) -> str:
    """Steps 1, 2, the tune line and the tuned verify lines of the README's rig walkthrough."""
    lines = rig_walkthrough_lines()
    stop = next(i for i, ln in enumerate(lines) if ln.startswith("# 3."))
    keep = lines[:stop] + [ln for ln in lines[stop:] if "torsion tune" in ln or "cl_tuned" in ln]
    assert any("torsion tune notch --fit" in ln for ln in keep) and sum("cl_tuned" in ln for ln in keep) == 2
    return "\n".join(keep).replace("out/rig", out_dir)


def test_readme_walkthrough_tuned_notch_measures_as_predicted(tmp_path):
    script = walkthrough_tuned(str(tmp_path))
    # the tuned run file names its controller and folder under out/rig: point them at this test's folder
    run = (ROOT / "runs" / "rig" / "notch_tuned.yaml").read_text().replace("out/rig", str(tmp_path))
    run = run.replace("../../torsion_rig_driver", str(ROOT / "torsion_rig_driver"))
    (tmp_path / "notch_tuned.yaml").write_text(run)
    script = script.replace("runs/rig/notch_tuned.yaml", str(tmp_path / "notch_tuned.yaml"))
    t0 = time.monotonic()
    # as a user types them (a first sweep that ends early still leaves its bag; the fit takes what was measured)
    r = subprocess.run(["bash", "-c", ". scripts/env.sh >/dev/null\n" + script], cwd=ROOT,
                       capture_output=True, text=True, timeout=1400, env={**os.environ}, start_new_session=True)
    wall_s = time.monotonic() - t0
    bode = tmp_path / "cl_tuned" / "bode.json"
    assert bode.is_file(), r.stdout[-4000:] + r.stderr[-3000:]
    tune = json.loads((tmp_path / "tune" / "tune.json").read_text())
    assert tune["feasible"], tune["binding"]
    pts = json.loads(bode.read_text())["points"]
    clean = [p for p in pts if (p.get("coherence") or 0.0) >= 0.99]
    print(f"tuned walkthrough {wall_s:.0f} s wall, load {os.getloadavg()[0]:.1f}; tuned worst TR "
          f"{tune['tuned_figures']['tr_mag_change_db']['worst']:.2f} dB (start "
          f"{tune['start_figures']['tr_mag_change_db']['worst']:.2f} dB) over {tune['plants']['count']} plants")
    for p in pts:
        print(f"  {p['w_rad_s']:8.2f} rad/s  {p['gain_db']:+8.3f} dB {p['phase_deg']:+8.2f} deg  error "
              f"{p['gain_error_db']:+.3f} dB {p['phase_error_deg']:+.2f} deg  coherence {p.get('coherence')}")
    assert len(clean) >= len(pts) / 2, f"only {len(clean)} of {len(pts)} points with coherence >= 0.99"
    bad = [p for p in clean if not (abs(p["gain_error_db"]) <= 0.5 and abs(p["phase_error_deg"]) <= 5.0)]
    assert not bad, bad

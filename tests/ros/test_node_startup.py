"""A node's start-up imports what it runs and nothing heavy it does not: importing any node
module (every executable of every node package) loads neither python-control, scipy.signal,
scipy.optimize nor matplotlib. Those imports cost ~2 s of CPU per process (python-control
alone 1.8 s on a 2-core machine); the laws and designs that need them import them when they
design (a notch controller still loads scipy.signal, at its first design)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from torsion_testing import ROOT

pytestmark = pytest.mark.ros

HEAVY = ("control", "scipy.signal", "scipy.optimize", "matplotlib")


def _node_modules() -> list[str]:
    out = []
    for pkg in ("torsion_plant", "torsion_control", "torsion_ros", "torsion_rig_driver"):
        for f in sorted((ROOT / pkg / pkg).glob("*.py")):
            if f.stem != "__init__" and "\ndef main(" in f.read_text():
                out.append(f"{pkg}.{f.stem}")
    return out


def test_no_node_module_imports_a_design_library():
    mods = _node_modules()
    assert len(mods) >= 15 and "torsion_plant.plant" in mods and "torsion_control.analyzer" in mods, mods
    code = ("import importlib, sys\n"
            f"for m in {mods!r}:\n"
            "    importlib.import_module(m)\n"
            f"print(sorted(h for h in {HEAVY!r} if h in sys.modules))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=Path(ROOT))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", f"node modules import {r.stdout.strip()} at start-up"

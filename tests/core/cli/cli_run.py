"""Run the installed ``torsion`` command in a subprocess, as a user's shell would."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "torsion_control" / "config"
TORSION = str(Path(sys.executable).parent / "torsion")


def torsion(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([TORSION, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout)

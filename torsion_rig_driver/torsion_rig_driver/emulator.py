"""Executable ``emulator``: the rig's three serial devices on pseudo-terminals.

A thin entry point; the emulator lives in the ROS-free core
(:mod:`torsion.rig.emulator`, the command in :mod:`torsion.rig.emulator.cli`;
options: ``emulator --help``). It prints the
device paths and, with ``--ports-json FILE``, writes them to FILE.
"""
from __future__ import annotations

import sys

from torsion.rig.emulator.cli import main as _main


def main(argv: list[str] | None = None) -> int:
    return _main(sys.argv[1:] if argv is None else argv)

"""Resonance equalization, voltage command (torsion.laws.re): the shared controller node (controller_node.py); parameters in config/re.yaml."""
from __future__ import annotations

from torsion_control.controller_node import main_for


def main(args: list[str] | None = None) -> int:
    return main_for("re", args)

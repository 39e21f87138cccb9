"""Sliding-mode control with boundary layer (torsion.laws.smc): the shared controller node (controller_node.py); parameters in config/smc.yaml."""
from __future__ import annotations

from torsion_control.controller_node import main_for


def main(args: list[str] | None = None) -> int:
    return main_for("smc", args)

"""P + notch at w_r (torsion.laws.notch): the shared controller node (controller_node.py); parameters in config/notch.yaml."""
from __future__ import annotations

from torsion_control.controller_node import main_for


def main(args: list[str] | None = None) -> int:
    return main_for("notch", args)

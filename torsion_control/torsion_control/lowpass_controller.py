"""P + 4th-order low-pass (torsion.laws.lowpass): the shared controller node (controller_node.py); parameters in config/lowpass.yaml."""
from __future__ import annotations

from torsion_control.controller_node import main_for


def main(args: list[str] | None = None) -> int:
    return main_for("lowpass", args)

"""Digital resonance equalization (torsion.laws.re_digital: the continuous RE matched at the loop
period, observer when the State has no current), voltage or duty command: the shared controller
node (controller_node.py); parameters in config/re_digital.yaml."""
from __future__ import annotations

from torsion_control.controller_node import main_for


def main(args: list[str] | None = None) -> int:
    return main_for("re_digital", args)

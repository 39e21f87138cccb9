"""P / PD position control on th_a (torsion.laws.p): the shared controller node (controller_node.py); parameters in config/p.yaml."""
from __future__ import annotations

from torsion_control.controller_node import main_for


def main(args: list[str] | None = None) -> int:
    return main_for("p", args)

"""Whalley & Ebrahimi modal output feedback (torsion.laws.modal): the shared controller node (controller_node.py); parameters in config/modal.yaml."""
from torsion_control.controller_node import main_for


def main(args=None) -> int:
    return main_for("modal", args)


if __name__ == "__main__":
    raise SystemExit(main())

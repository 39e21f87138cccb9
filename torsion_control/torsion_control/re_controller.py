"""Resonance equalization, voltage command (torsion.laws.re): the shared controller node (controller_node.py); parameters in config/re.yaml."""
from torsion_control.controller_node import main_for


def main(args=None) -> int:
    return main_for("re", args)


if __name__ == "__main__":
    raise SystemExit(main())

"""P + notch at w_r (torsion.laws.notch): the shared controller node (controller_node.py); parameters in config/notch.yaml."""
from torsion_control.controller_node import main_for


def main(args=None) -> int:
    return main_for("notch", args)


if __name__ == "__main__":
    raise SystemExit(main())

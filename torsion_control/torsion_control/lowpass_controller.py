"""P + 4th-order low-pass (torsion.laws.lowpass): the shared controller node (controller_node.py); parameters in config/lowpass.yaml."""
from torsion_control.controller_node import main_for


def main(args=None) -> int:
    return main_for("lowpass", args)


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmarks behind ``torsion bench <name>``: each module ``torsion.bench.<name>``
defines ``add_arguments(parser)`` and ``run(args) -> dict`` of figures whose keys
end in their unit. They start the installed node executables as separate
processes (this package never imports rclpy itself)."""

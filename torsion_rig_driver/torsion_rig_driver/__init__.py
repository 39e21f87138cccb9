"""Serial driver for the physical torsion rig (two US Digital AD4-B encoder readers, MicroMo MVP 2001 drive) and an emulator of that rig on pseudo-terminals."""

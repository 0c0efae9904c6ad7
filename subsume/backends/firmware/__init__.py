"""The firmware backend: a robot's compiled firmware on an emulated board (simavr) in the
simulated arena, driven by the host over serial protocol v2 (see ``docs/hardware.md``)."""

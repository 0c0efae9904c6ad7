"""From a robot file to a board: its ``hardware:`` section, the boards' pins, the generated
firmware (``subsume firmware``). See ``docs/hardware.md``."""

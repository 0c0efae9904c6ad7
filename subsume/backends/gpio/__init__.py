"""The Raspberry Pi backend: a robot wired to a Pi's GPIO header, driven through gpiozero
(the ``gpio`` extra), or on gpiozero's mock pins with the simulator behind them
(``run --backend gpio --mock-pins``). See ``docs/hardware.md``.

Nothing is imported here: gpiozero is loaded only by the modules that drive pins.
"""

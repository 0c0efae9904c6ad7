"""A calibration's converter for a known count gives the general converter's values to the bit."""

from __future__ import annotations

import random

from subsume.sensors.calibration import LinearCalibration, SharpIrCalibration


def _bits(values: tuple[float, ...]) -> list[str]:
    return [v.hex() for v in values]


def test_the_light_sensors_converter_for_four_gives_the_general_ones_values() -> None:
    rng = random.Random(1)
    for cal in (
        LinearCalibration(),
        LinearCalibration(scale=-0.37, offset=0.0),
        LinearCalibration(scale=0.002, offset=-0.25),
    ):
        general, four = cal.converter(), cal.converter(4)
        assert four is not general
        for _ in range(2000):
            raws = tuple(rng.randint(-3, 1100) for _ in range(4))
            assert _bits(four(raws)) == _bits(general(raws))
        assert _bits(four((0, 0, 0, 0))) == _bits(general((0, 0, 0, 0)))  # -0.0 + 0.0
        assert four((5, 6)) == general((5, 6))  # another length: the general way
        assert four([1, 2, 3, 4]) == general((1, 2, 3, 4))


def test_the_rangefinders_converter_for_two_gives_the_general_ones_values() -> None:
    for cal in (SharpIrCalibration(), SharpIrCalibration(v0_v=0.5, min_m=0.2, max_m=1.5)):
        general, two = cal.converter(), cal.converter(2)
        assert two is not general
        for r0 in range(-3, 1100, 7):
            for r1 in (-1, 0, 20, 21, 50, 100, 300, 600, 1023, r0):
                assert _bits(two((r0, r1))) == _bits(general((r0, r1)))
        assert two((300,)) == general((300,))
        assert two((300, 400, 500)) == general((300, 400, 500))

"""Raw sensor counts to calibrated values, the same way for the simulator and the hardware.

>>> from subsume.sensors.calibration import SharpIrCalibration
>>> round(calibrate(SharpIrCalibration(), 300), 2)
0.2
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from subsume.sensors.calibration import LinearCalibration, SharpIrCalibration


def calibrate(cfg: LinearCalibration | SharpIrCalibration, raw: int) -> float:
    """One raw reading as a calibrated value (light units, or metres for a rangefinder)."""
    return cfg.converter()((raw,))[0]


def calibrate_all(
    cfg: LinearCalibration | SharpIrCalibration, raws: Iterable[int]
) -> tuple[float, ...]:
    """Every reading of a multi-channel sensor, calibrated (see :func:`make_calibrator`)."""
    return cfg.converter()(tuple(raws))


def make_calibrator(
    cfg: LinearCalibration | SharpIrCalibration,
) -> Callable[[tuple[int, ...]], tuple[float, ...]]:
    """A function calibrating a whole reading, with the constants bound once (the hot path)."""
    return cfg.converter()

"""Raw sensor counts to calibrated values, the same way for the simulator and the hardware.

>>> from subsume.config.robot import SharpIrCalibration
>>> round(calibrate(SharpIrCalibration(), 300), 2)
0.2
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from subsume.config.robot import LinearCalibration, SharpIrCalibration


def calibrate(cfg: LinearCalibration | SharpIrCalibration, raw: int) -> float:
    """One raw reading as a calibrated value (light units, or metres for a rangefinder)."""
    return make_calibrator(cfg)((raw,))[0]


def calibrate_all(
    cfg: LinearCalibration | SharpIrCalibration, raws: Iterable[int]
) -> tuple[float, ...]:
    """Every reading of a multi-channel sensor, calibrated (see :func:`make_calibrator`)."""
    return make_calibrator(cfg)(tuple(raws))


def make_calibrator(
    cfg: LinearCalibration | SharpIrCalibration,
) -> Callable[[tuple[int, ...]], tuple[float, ...]]:
    """A function calibrating a whole reading, with the constants bound once (the hot path)."""
    if isinstance(cfg, LinearCalibration):
        scale, offset = cfg.scale, cfg.offset

        def linear(raws: tuple[int, ...]) -> tuple[float, ...]:
            return tuple([raw * scale + offset for raw in raws])

        return linear
    per_count, k, v0, b = cfg.volts_per_count, cfg.k_vm, cfg.v0_v, cfg.b_m
    lo, hi = cfg.min_m, cfg.max_m

    def sharp_ir(raws: tuple[int, ...]) -> tuple[float, ...]:
        out = []
        for raw in raws:
            volts = raw * per_count
            if volts <= v0:
                out.append(hi)
                continue
            d = k / (volts - v0) - b
            out.append(lo if d < lo else hi if d > hi else d)
        return tuple(out)

    return sharp_ir

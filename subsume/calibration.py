"""Raw sensor counts to calibrated values, the same way for the simulator and the hardware.

>>> from subsume.config.robot import SharpIrCalibration
>>> round(calibrate(SharpIrCalibration(), 300), 2)
0.2
"""

from __future__ import annotations

from collections.abc import Iterable

from subsume.config.robot import LinearCalibration, SharpIrCalibration


def calibrate(cfg: LinearCalibration | SharpIrCalibration, raw: int) -> float:
    """One raw reading as a calibrated value (light units, or metres for a rangefinder)."""
    if isinstance(cfg, LinearCalibration):
        return raw * cfg.scale + cfg.offset
    volts = raw * cfg.volts_per_count
    if volts <= cfg.v0_v:
        return cfg.max_m
    distance = cfg.k_vm / (volts - cfg.v0_v) - cfg.b_m
    if distance < cfg.min_m:
        return cfg.min_m
    if distance > cfg.max_m:
        return cfg.max_m
    return distance


def calibrate_all(
    cfg: LinearCalibration | SharpIrCalibration, raws: Iterable[int]
) -> tuple[float, ...]:
    """Every reading of a multi-channel sensor, calibrated."""
    if isinstance(cfg, LinearCalibration):
        scale, offset = cfg.scale, cfg.offset
        return tuple(raw * scale + offset for raw in raws)
    return tuple(calibrate(cfg, raw) for raw in raws)

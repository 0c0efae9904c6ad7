"""How to draw each sensor of a trace, asked of its kind (see :meth:`SensorConfig.view`).

The trace header holds the robot file's sensors as plain data; each is validated again by its
kind's model so that views never need to know a kind. A sensor whose kind is not installed
(a plug-in missing here) is shown as numbers only.
"""

from __future__ import annotations

import math
from typing import Any

from subsume.schema.sensor import SensorView

__all__ = ["sensor_views", "view_meta"]


def sensor_views(header: dict[str, Any]) -> dict[str, SensorView]:
    """Each sensor's :class:`SensorView`, by signal name, from a trace header."""
    from subsume.schema.plugins import SENSOR_KINDS

    config = header.get("config")
    config = config if isinstance(config, dict) else {}
    sensors = config.get("sensors")
    body = config.get("body")
    radius = body.get("radius_m", 0.12) if isinstance(body, dict) else 0.12
    if not isinstance(radius, int | float) or not math.isfinite(radius):
        radius = 0.12
    out: dict[str, SensorView] = {}
    if not isinstance(sensors, dict):
        return out
    for name, data in sensors.items():
        if not isinstance(data, dict) or not isinstance(data.get("kind"), str):
            continue
        try:
            cfg = SENSOR_KINDS.resolve(data["kind"]).model_validate(data)
            out[str(name)] = cfg.view(float(radius))
        except Exception:  # an unknown or changed kind: no drawing, the numbers still show
            continue
    return out


def view_meta(view: SensorView) -> dict[str, Any]:
    """A view as JSON for the replay page."""
    return {
        "bar": None if view.bar is None else list(view.bar),
        "rays": None if view.rays is None else list(view.rays),
        "unit": view.unit,
        "marker": view.marker,
        "states": None if view.states is None else list(view.states),
        "poses": [
            [round(p.x_m, 4), round(p.y_m, 4), round(math.degrees(p.heading_rad), 2)]
            for p in view.poses
        ],
    }

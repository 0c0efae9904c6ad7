"""light_seek with ambient: estimate: the light that is ambient here, in dim and bright rooms."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from conftest import REPO, make_config, run_fake

from subsume.behaviours.light_seek import AmbientEstimate, LightSeek
from subsume.core.files import load_robot

NOISE = 0.005  # the light sensors' default noise
#: robot4's own goal seeking thresholds, as robots/robot4.yaml has them.
_GOAL = {b.name: b for b in load_robot(REPO / "robots" / "robot4.yaml").behaviours}["goal_seeking"]
ESTIMATE = {key: _GOAL.params[key] for key in ("ambient", "above_ambient", "contrast")}


def noisy(level: Callable[[float], tuple[float, ...]]) -> Callable[[float], tuple[float, ...]]:
    """Readings of ``level(t)`` with the sensors' noise, the same for the same t."""

    def read(t: float) -> tuple[float, ...]:
        rng = np.random.default_rng(round(t * 1000))
        clean = level(t)
        return tuple(float(v) for v in clean + rng.normal(0.0, NOISE, len(clean)))

    return read


def seek(light: Callable[[float], tuple[float, ...]], duration: float, **params: Any) -> Any:
    cfg = make_config(
        [
            {"name": "seek", "type": "light_seek", "priority": 20, "inputs": {"light": "light"},
             "params": params},
            {"name": "walk", "type": "t_scripted", "priority": 10,
             "params": {"script": [[0.0, "forward"]]}},
        ]
    )  # fmt: skip
    states: list[Any] = []
    result, _, runtime = run_fake(
        cfg, duration, script={"light": light}, on_iteration=lambda rt, s: states.append(s)
    )
    return result, runtime, states


def lamp_on_the_right_from(t0: float, room: float) -> Callable[[float], tuple[float, ...]]:
    # A bulb 0.06 above the room's light on the rightmost sensor, less on the next one.
    def level(t: float) -> tuple[float, ...]:
        if t < t0:
            return (room, room, room, room)
        return (room + 0.06, room + 0.03, room, room)

    return noisy(level)


@pytest.mark.parametrize("room", [0.08, 0.26])
def test_the_estimate_converges_to_the_room_s_light(room: float) -> None:
    _, runtime, _ = seek(lamp_on_the_right_from(5.0, room), 30.0, **ESTIMATE)
    [behaviour] = [b for b in runtime.behaviours if isinstance(b, LightSeek)]
    assert behaviour.estimate is not None
    assert behaviour.estimate.level == pytest.approx(room, abs=2 * NOISE)


@pytest.mark.parametrize("room", [0.08, 0.15, 0.26])
def test_in_dim_and_bright_rooms_a_bulb_in_view_is_sought(room: float) -> None:
    _, _, states = seek(lamp_on_the_right_from(5.0, room), 15.0, **ESTIMATE)
    before = [s for s in states if s.iteration / 20 < 5.0]
    after = [s for s in states if s.iteration / 20 >= 5.5]
    assert all(s.winner == "walk" for s in before)
    assert all(s.winner == "seek" and s.move == "arc_right" for s in after)


def test_a_fixed_ambient_tuned_for_one_room_misses_the_bulb_in_a_dimmer_one() -> None:
    # robot4's old fixed threshold, 0.18 for a room of 0.15: in a room of 0.08 the same bulb
    # reads 0.14 and is never sought. The estimate is what makes one file work in both.
    result, _, _ = seek(lamp_on_the_right_from(5.0, 0.08), 15.0, ambient=0.18, contrast=0.02)
    assert result.wins["seek"] == 0


@pytest.mark.parametrize("room", [0.02, 0.08, 0.15, 0.26, 0.6])
def test_uniform_light_never_fires_at_any_level(room: float) -> None:
    result, _, _ = seek(noisy(lambda t: (room,) * 4), 120.0, **ESTIMATE)
    assert result.wins["seek"] == 0


def test_room_light_coming_on_does_not_fire_while_the_estimate_catches_up() -> None:
    def level(t: float) -> tuple[float, ...]:
        return (0.08,) * 4 if t < 10.0 else (0.26,) * 4

    result, runtime, _ = seek(noisy(level), 60.0, **ESTIMATE)
    assert result.wins["seek"] == 0
    [behaviour] = [b for b in runtime.behaviours if isinstance(b, LightSeek)]
    assert behaviour.estimate is not None
    assert behaviour.estimate.level == pytest.approx(0.26, abs=2 * NOISE)


def test_a_bulb_in_view_for_a_long_time_does_not_drag_the_estimate_up() -> None:
    # The darkest sensor still reads the room: the estimate stays there.
    est = AmbientEstimate(smooth_s=0.15, rise_s=10.0)
    for _ in range(20 * 120):
        est.update((0.5, 0.4, 0.2, 0.10), dt_s=0.05)
    assert est.level == pytest.approx(0.10)

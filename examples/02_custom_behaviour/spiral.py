"""A behaviour defined right here, used from a robot file by its import path.

``spiral_robot.yaml`` names this class as ``type: spiral:Spiral``: module ``spiral`` (this
file, importable because Python puts a script's folder on ``sys.path``), class ``Spiral``.
Running this file loads that robot file and runs it in simulation.
"""

from __future__ import annotations

import argparse
import asyncio
from collections.abc import Sequence
from pathlib import Path

from pydantic import Field, model_validator

import subsume

ROBOT_FILE = Path(__file__).resolve().parent / "spiral_robot.yaml"


class SpiralParams(subsume.StrictModel):
    """Units in the names, defaults here: the robot file only says what differs."""

    outer_power: float = Field(0.8, gt=0, le=1, description="power of the outer wheel")
    inner_start: float = Field(0.0, ge=-1, le=1, description="inner wheel's power at first")
    growth_per_s: float = Field(
        0.02, gt=0, description="how fast the inner wheel catches up, power per second"
    )
    step_s: float = Field(0.25, gt=0, description="how often the powers change, seconds")

    @model_validator(mode="after")
    def _inner_below_outer(self) -> SpiralParams:
        if self.inner_start >= self.outer_power:
            raise ValueError("inner_start must be below outer_power, or there is no spiral")
        return self


class Spiral(subsume.Behaviour[SpiralParams]):
    """Arcs left ever more widely, then starts a new spiral: it always wants control."""

    ALWAYS_ACTIVE = True

    async def run(self) -> None:
        p = self.params
        inner = p.inner_start
        while True:
            self.propose((inner, p.outer_power))
            await asyncio.sleep(p.step_s)
            inner += p.growth_per_s * p.step_s
            if inner >= p.outer_power:
                inner = p.inner_start
                self.emit("spiral_restart")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="run spiral_robot.yaml in simulation")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    args = parser.parse_args(argv)

    robot = subsume.load_robot(ROBOT_FILE)  # resolves spiral:Spiral, so this module is imported
    result = subsume.run(ROBOT_FILE, seed=args.seed, duration_s=args.duration)

    layers = ", ".join(f"{b.name} ({b.type})" for b in robot.behaviours)
    print(f"layers: {layers}")
    print(f"{result.sim_time_s:.0f} s simulated, {result.backend['distance_m']:.1f} m driven")
    print(f"spirals restarted: {result.count('spiral_restart')}")
    for name, share in sorted(result.control_share.items(), key=lambda kv: -kv[1]):
        print(f"  {name:<8} {share * 100:5.1f} % of control iterations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

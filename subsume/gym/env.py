"""``subsume/LightSeek-v0``: a robot file's stack with a trainer's agent as one of its layers.

The environment runs the robot the one way subsume runs a robot, a
:class:`~subsume.core.session.Session` on the simulator in virtual time, and adds no run of
its own. The robot file's stack is cut down to its *shield* (the layers that stay above the
agent: robot4's bucket avoidance and slip recovery) with the agent's layer under it, so the
agent's action goes through the same arbitration as any layer's proposal.

One step is one control period. The session's loop stops at each control iteration's
instant, after the sensors' readings for it and every layer's reaction to them, and before
the iteration picks (a timer that stops the loop: ``run_forever`` runs it to the next
instant, and it stands still in between). The step's action is then the agent's proposal
for that iteration; the physics runs to the next instant under whatever won it.

>>> import gymnasium, subsume.gym
>>> env = gymnasium.make("subsume/LightSeek-v0")
>>> obs, info = env.reset(seed=1)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
>>> info["winner"] in ("agent", "bucket_avoidance", "slip_recovery")
True
>>> env.close()
"""

from __future__ import annotations

import asyncio
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from subsume.backends.sim.backend import SimBackend
from subsume.backends.sim.config import sim_settings
from subsume.behaviours.policy import ObservationReader, observation_parts
from subsume.core.clock import new_loop
from subsume.core.files import load_arena, load_robot
from subsume.core.observer import Observer
from subsume.core.session import Session
from subsume.errors import UsageError
from subsume.gym.agent import AGENT_TYPE, Agent
from subsume.schema.backend import RunContext
from subsume.schema.robot import BehaviourConfig, RobotConfig

if TYPE_CHECKING:
    from subsume.backends.sim.world import World
    from subsume.core.motor import MotorState
    from subsume.core.observer import RunView
    from subsume.schema.arena import ArenaConfig

__all__ = [
    "DEFAULT_ROBOT",
    "GENERATED",
    "LightSeekEnv",
    "StepOutcome",
    "agent_config",
    "default_reward",
    "shield_layers",
]

#: robot4's robot file, beside the package in a checkout (else looked for in the folder
#: the process runs in).
_HERE = Path(__file__).resolve().parents[2] / "robots" / "robot4.yaml"
DEFAULT_ROBOT = _HERE if _HERE.is_file() else Path("robots/robot4.yaml")
#: ``arena=GENERATED``: a generated room each episode (``subsume arena generate``).
GENERATED = "generated"
AGENT = "agent"


@dataclass(frozen=True)
class StepOutcome:
    """What one step did, for a reward function."""

    #: Lit bulbs reached during the step.
    bulbs: int
    #: Bucket contacts that began during the step.
    bucket_contacts: int
    #: How much nearer the robot came to the bulb that was lit at the step's start, metres.
    progress_m: float
    #: The layer that drove the step ("none" when nobody proposed).
    winner: str
    #: True when the winner is one of the shield's layers.
    shielded: bool


def default_reward(outcome: StepOutcome) -> float:
    """+10 a bulb, -10 a bucket contact, +1 a metre nearer the lit bulb."""
    return 10.0 * outcome.bulbs - 10.0 * outcome.bucket_contacts + outcome.progress_m


def shield_layers(config: RobotConfig, shield: bool | Sequence[str] | None) -> list[str]:
    """The names of the layers that stay above the agent.

    ``True``: every layer ranked above the robot's highest ``light_seek`` or ``policy``
    layer (robot4: bucket avoidance and slip recovery), or every layer of a robot file that
    has neither (a file that is only a shield); ``False`` or None: none; a list: those layers.
    """
    enabled = [b for b in config.behaviours if b.enabled]
    if shield is None or shield is False:
        return []
    if shield is True:
        seekers = [b.priority for b in enabled if b.type in ("light_seek", "policy")]
        top = max(seekers, default=-math.inf)
        return [b.name for b in enabled if b.priority > top]
    if isinstance(shield, str):
        shield = [shield]
    names = {b.name for b in enabled}
    unknown = [n for n in shield if n not in names]
    if unknown:
        raise UsageError(
            f"shield names no layer '{unknown[0]}' of robot '{config.robot}'"
            f" (its layers: {', '.join(b.name for b in enabled)})"
        )
    return list(shield)


def agent_config(config: RobotConfig, shield: Sequence[str]) -> RobotConfig:
    """``config`` with only the ``shield`` layers, and the agent's layer under them."""
    if config.wires:
        raise UsageError(
            f"robot '{config.robot}' has wires; the environment runs strict-priority stacks"
        )
    kept = [b for b in config.behaviours if b.enabled and b.name in shield]
    priority = min(b.priority for b in kept) - 1 if kept else 0
    agent = BehaviourConfig(name=AGENT, type=AGENT_TYPE, priority=priority)
    names = {b.name for b in kept}
    duty = [rule for rule in config.motor.duty if rule.behaviour in names]
    return config.model_copy(
        update={
            "behaviours": [*kept, agent],
            "motor": config.motor.model_copy(update={"duty": duty}),
        }
    )


@functools.lru_cache(maxsize=256)
def _generated(seed: int) -> ArenaConfig:
    # Generating a room takes a tenth of a second or so (its reachability checks); a
    # trainer comes back to the same rooms (a frozen model: nothing mutates it).
    from subsume.schema.generate import generate_arena

    return generate_arena(seed)


class _Pacer(Observer):
    """Stops the session's loop at each control instant, before its iteration."""

    def __init__(self, env: LightSeekEnv) -> None:
        self._env = env
        self.t0 = 0.0
        self.winner = "none"
        self.run: RunView | None = None

    def start(self, run: RunView) -> None:
        self.run = run
        self.t0 = run.time()
        self._env._started(run)

    def iteration(self, now: float, state: MotorState) -> None:
        self.winner = state.winner or "none"


class LightSeekEnv(gym.Env[np.ndarray, Any]):
    """A robot file's shield over a trainer's agent, in an arena, one control period a step.

    ``robot``: a robot file (default: robot4). ``arena``: an arena file, ``"generated"`` (a
    generated room each episode: training rooms are seeds 0..9999, reset with
    ``options={"arena_seed": k}`` for a given one, k >= 10000 held out) or None (the robot
    file's). ``shield``: see :func:`shield_layers`. ``duration_s``: an episode's length
    (then it is truncated). ``actions``: ``"powers"`` (a ``Box`` of two wheel powers in
    [-1, 1]) or ``"moves"`` (``Discrete``: ``stop`` and the robot's named moves, in file
    order). ``reward``: a function of a :class:`StepOutcome` (default
    :func:`default_reward`). ``terminate_on``: what ends an episode: ``"bulb"`` (a lit bulb
    reached), ``"bucket"`` (a bucket touched).

    Observation: every sensor of the robot file, in its order, as float32 (the
    observation space's ``parts`` name each sensor's values and unit): robot4 gives light
    x4 (calibrated, 0 dark to 1 bright), range x2 (metres, 0 to 0.8) and its encoder's ticks
    over the last period. ``info``: ``winner`` (the layer that drove the step), ``shielded``
    (it was a shield layer), ``bucket_contacts`` and ``bulbs_reached`` (the episode's so
    far), ``t_s`` (the run's clock), ``arena_seed`` (a generated room's seed, else -1).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - Gymnasium's own shape

    def __init__(
        self,
        robot: str | Path | None = None,
        arena: str | Path | ArenaConfig | None = None,
        shield: bool | Sequence[str] = True,
        *,
        duration_s: float = 60.0,
        actions: str = "powers",
        reward: Callable[[StepOutcome], float] | None = None,
        terminate_on: Sequence[str] = ("bulb", "bucket"),
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise UsageError(f"render_mode {render_mode!r}: this environment draws nothing")
        self.robot_file = Path(robot) if robot is not None else DEFAULT_ROBOT
        base = load_robot(self.robot_file)
        self.shield = shield_layers(base, shield)
        self.config = agent_config(base, self.shield)
        sensors = list(base.sensors)
        self.parts = observation_parts(base, sensors)
        reader = ObservationReader(self.parts, [])
        self._low, self._high = reader.low, reader.high
        self.observation_space = spaces.Box(self._low, self._high, dtype=np.float32)
        self.moves: list[str] = ["stop", *base.motor.moves]
        self._move_powers = {"stop": (0.0, 0.0), **base.motor.moves}
        if actions == "powers":
            self.action_space: spaces.Space[Any] = spaces.Box(-1.0, 1.0, (2,), np.float32)
        elif actions == "moves":
            self.action_space = spaces.Discrete(len(self.moves))
        else:
            raise UsageError(f"actions must be 'powers' or 'moves', not {actions!r}")
        self._discrete = actions == "moves"
        unknown = set(terminate_on) - {"bulb", "bucket"}
        if unknown:
            raise UsageError(f"terminate_on takes 'bulb' and 'bucket', not {sorted(unknown)}")
        self.terminate_on = frozenset(terminate_on)
        self._ends_at_bulb = "bulb" in self.terminate_on
        self._ends_at_bucket = "bucket" in self.terminate_on
        self._shield_names = frozenset(self.shield)
        self.reward_fn = reward or default_reward
        if not 0 < duration_s <= 86_400:
            raise UsageError(f"duration_s must be in (0, 86400], not {duration_s}")
        self.period_s = 1.0 / base.motor.rate_hz
        self.max_steps = max(1, round(duration_s / self.period_s))
        self.physics_dt_s = sim_settings(base).physics_dt_s
        self._generated = isinstance(arena, str) and arena == GENERATED
        self._arena: ArenaConfig | None = None
        if not self._generated:
            if arena is None or isinstance(arena, str | Path):
                context = RunContext(
                    seed=0,
                    robot_file=self.robot_file,
                    options={} if arena is None else {"arena": arena},
                )
                self._arena = load_arena(sim_settings(base).arena_path(context))
            else:
                self._arena = arena
        self.render_mode = None
        # One episode's run.
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task[Any] | None = None
        self._session: Session | None = None
        self._pacer: _Pacer | None = None
        self._agent: Agent | None = None
        self._stop_at: asyncio.TimerHandle | None = None
        self._reader: ObservationReader | None = None
        self._backend: SimBackend | None = None
        self._k = 0
        self._arena_seed = -1
        #: (bulbs reached, bucket contacts) at the end of the last step (or of the reset).
        self._counts_then = (0, 0)

    def layout(self) -> dict[str, np.ndarray]:
        """The observation's layout, for a policy file (:class:`MlpPolicy`'s keywords):
        the sensors' names, which values are counters' changes, and the bounds."""
        counters = [p.counter for p in self.parts for _ in range(p.size)]
        return {
            "inputs": np.array([p.signal for p in self.parts]),
            "counters": np.array(counters, dtype=bool),
            "obs_low": self._low.copy(),
            "obs_high": self._high.copy(),
        }

    @property
    def world(self) -> World | None:
        """The running episode's simulated world (the truth: poses, buckets), None between
        episodes. For scripted agents and tests; an agent that is to run on a robot must
        see only the observation."""
        return self._backend.world if self._backend is not None else None

    # The run of an episode.

    def _started(self, run: RunView) -> None:
        """The session is open, its clock about to run (the pacer's start)."""
        names = [p.signal for p in self.parts]
        self._reader = ObservationReader(self.parts, [run.bus[n] for n in names])
        self._reader.start()
        agent = next(b for b in run.behaviours if b.name == AGENT)
        assert isinstance(agent, Agent)
        self._agent = agent
        self._pause_at(1)

    def _pause_at(self, k: int) -> None:
        loop, pacer = self._loop, self._pacer
        assert loop is not None and pacer is not None
        # The same sum as the control loop's own instants, so the two fall together.
        # loop.stop: the loop ends its pass (the other callbacks due now run) and returns
        # from run_forever; a future and run_until_complete cost a third more per step.
        self._stop_at = loop.call_at(pacer.t0 + k * self.period_s, loop.stop)

    def _advance(self) -> bool:
        """Run the loop to the next pause; False when the run ended instead."""
        loop, task = self._loop, self._task
        assert loop is not None and task is not None
        loop.run_forever()
        if task.done():
            task.result()  # a run that failed raises here
            return False
        return True

    def _end(self) -> None:
        loop, task, session = self._loop, self._task, self._session
        self._loop = self._task = self._session = None
        if self._stop_at is not None:
            self._stop_at.cancel()  # else it would stop the loop as the run winds up
            self._stop_at = None
        self._agent = self._reader = self._backend = None
        if loop is None:
            return
        try:
            if task is not None and not task.done() and session is not None:
                session.request_stop("episode over")
                loop.run_until_complete(task)
        finally:
            loop.close()

    def _world_counts(self) -> tuple[int, int]:
        world = self._backend.world if self._backend is not None else None
        if world is None:
            return 0, 0
        counts = world.event_counts
        return counts["bulb_reached"], counts["bucket_contact"]

    def _arena_for(self, options: dict[str, Any] | None) -> ArenaConfig:
        if not self._generated:
            assert self._arena is not None
            self._arena_seed = -1
            return self._arena
        from subsume.schema.generate import HOLDOUT_FIRST_SEED

        given = (options or {}).get("arena_seed")
        if given is None:
            self._arena_seed = int(self.np_random.integers(HOLDOUT_FIRST_SEED))
        else:
            self._arena_seed = int(given)
        return _generated(self._arena_seed)

    # Gymnasium's interface.

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._end()
        arena = self._arena_for(options)
        run_seed = int(self.np_random.integers(2**31)) if seed is None else int(seed)
        self._backend = SimBackend(
            self.config, arena, seed=run_seed, physics_dt_s=self.physics_dt_s
        )
        self._pacer = _Pacer(self)
        self._session = Session(
            self.config,
            backend=self._backend,
            seed=run_seed,
            duration_s=None,
            observers=[self._pacer],
            robot_file=self.robot_file,
            # Between two steps the loop stands still for as long as the trainer takes,
            # which a watchdog on the wall clock cannot tell from a hung behaviour.
            hang_after_s=math.inf,
        )
        self._loop = loop = new_loop(virtual=True)
        self._task = self._loop.create_task(self._session.run(), name="episode")
        self._task.add_done_callback(lambda _: loop.stop())
        self._k = 0
        if not self._advance():
            raise RuntimeError("the episode's run ended before its first step")
        assert self._reader is not None
        self._counts_then = self._world_counts()
        return self._reader.read(), {
            "bucket_contacts": 0,
            "bulbs_reached": 0,
            "t_s": round(self._time(), 9),
            "arena_seed": self._arena_seed,
        }

    def _time(self) -> float:
        loop, pacer = self._loop, self._pacer
        return 0.0 if loop is None or pacer is None else loop.time() - pacer.t0

    def _powers_of(self, action: Any) -> tuple[float, float]:
        if self._discrete:
            return self._move_powers[self.moves[int(action)]]
        values = (
            action.tolist() if isinstance(action, np.ndarray) and action.shape == (2,) else None
        )
        if values is None:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
            if a.shape != (2,):
                raise ValueError(f"an action is two wheel powers, not {a.shape[0]} values")
            values = a.tolist()
        left, right = values
        # NaN fails both comparisons: it becomes 0.0, as the drive would take it.
        left = (left if left <= 1.0 else 1.0) if left >= -1.0 else -1.0 if left < -1.0 else 0.0
        right = (right if right <= 1.0 else 1.0) if right >= -1.0 else -1.0 if right < -1.0 else 0.0
        return (float(left), float(right))

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        agent, pacer, reader, world = self._agent, self._pacer, self._reader, self.world
        if agent is None or pacer is None or reader is None or world is None:
            raise gym.error.ResetNeeded("call reset() before step(), and again after an end")
        # The loop stands still between two steps: the counts and the pose at this step's
        # start are those at the previous step's end.
        state, counts = world.state, world.event_counts
        bulbs0, contacts0 = self._counts_then
        lamp = state.lit_lamp
        lamps = world.lamp_positions_m
        if lamp is None:
            before = 0.0
        else:
            lx, ly = lamps[lamp]
            before = math.hypot(lx - state.x_m, ly - state.y_m)
        agent.drive(self._powers_of(action))
        self._k += 1
        self._pause_at(self._k + 1)
        running = self._advance()
        bulbs, contacts = counts["bulb_reached"], counts["bucket_contact"]
        self._counts_then = (bulbs, contacts)
        progress = 0.0 if lamp is None else before - math.hypot(lx - state.x_m, ly - state.y_m)
        winner = pacer.winner
        shielded = winner in self._shield_names
        outcome = StepOutcome(bulbs - bulbs0, contacts - contacts0, progress, winner, shielded)
        obs = reader.read()
        terminated = (self._ends_at_bulb and bulbs > 0) or (self._ends_at_bucket and contacts > 0)
        truncated = not terminated and (self._k >= self.max_steps or not running)
        info = {
            "winner": winner,
            "shielded": shielded,
            "bucket_contacts": contacts,
            "bulbs_reached": bulbs,
            "t_s": round(self._time(), 9),
            "arena_seed": self._arena_seed,
        }
        reward = float(self.reward_fn(outcome))
        if terminated or truncated:
            self._end()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self._end()
        super().close()

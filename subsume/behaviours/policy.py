"""A trained policy as a layer: ``type: policy`` runs a small network on the robot's sensors.

Every control period (the period of its first input: robot4's light sensors, 20 Hz, the
control rate) the layer reads its inputs, in the order the robot file binds them, as one
vector of floats (:class:`ObservationReader`: the same vector :mod:`subsume.gym` gives a
trainer), runs the policy and proposes its two outputs as ``(left, right)`` powers. It
proposes at the instant of the control iteration, before it, so what it proposes drives at
once, as an agent's action does in the Gymnasium environment; layers above it still win
when they want control (the shield).

Two file formats:

* ``.npz``: a numpy MLP, in the base install. Arrays ``W0, b0, W1, b1, ...`` (``Wk`` of
  shape ``(out, in)``), ``tanh`` after every layer, the last one's two outputs being the
  powers; optional ``obs_offset`` and ``obs_scale`` (the input is ``(obs - obs_offset) *
  obs_scale``), ``inputs`` (the signal names it was trained on, for messages) and the
  observation's layout as the environment gave it: ``counters`` (which values are a
  counter's change over one period) and ``obs_low``/``obs_high`` (the bounds it clipped to).
* ``.onnx``: any model with one float input of shape ``(1, n)`` or ``(n,)`` and one output
  of two values, run by onnxruntime (the ``onnx`` extra); outputs are clipped to [-1, 1].

A file whose input size differs from what the bound sensors give is refused when the robot
file is loaded, at the ``file`` line.

>>> import numpy as np
>>> mlp = MlpPolicy([np.zeros((2, 3))], [np.array([0.5, -0.5])])
>>> mlp.input_size, [round(float(v), 3) for v in mlp.act(np.zeros(3, dtype=np.float32))]
(3, [0.462, -0.462])
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from pydantic import BaseModel, Field

from subsume.core.behaviour import Behaviour, SignalInfo
from subsume.core.registry import register
from subsume.schema.base import StrictModel
from subsume.text import plural

if TYPE_CHECKING:
    import numpy as np

    from subsume.core.signals import Signal
    from subsume.schema.robot import RobotConfig

__all__ = [
    "COUNTER_LIMIT",
    "MlpPolicy",
    "ObservationPart",
    "ObservationReader",
    "Policy",
    "PolicyModel",
    "PolicyParams",
    "load_policy",
    "observation_parts",
    "save_mlp",
]

#: A counter (an encoder) is observed as its change over one control period, within this.
COUNTER_LIMIT = 1000.0
#: A reading with no drawing range (a heading, odometry) is clipped to within this.
VALUE_LIMIT = 1e6
#: The input slots a policy layer may bind, each to a sensor of the robot; the policy sees
#: them in the order the robot file lists them.
SLOTS = ("light", "range", "encoder", "sonar", "line", "bump", "heading", "odometry")


@dataclass(frozen=True)
class ObservationPart:
    """One sensor's share of the observation vector."""

    #: The signal's name in the robot file.
    signal: str
    #: How many values it adds (the sensor's element count).
    size: int
    low: float
    high: float
    #: What the values are in (``m``, ``ticks per control period``, ``calibrated light``...).
    unit: str
    #: True for a counter (an encoder): observed as its change since the previous period.
    counter: bool


def observation_parts(config: RobotConfig, signals: Sequence[str]) -> list[ObservationPart]:
    """The observation layout of ``signals`` (sensor names of ``config``), in that order."""
    parts: list[ObservationPart] = []
    for name in signals:
        cfg = config.sensors[name]
        view = cfg.view(config.body.radius_m)
        counter = type(cfg).board_input == "counter"
        if counter:
            low, high, unit = -COUNTER_LIMIT, COUNTER_LIMIT, f"{view.unit or 'counts'} per period"
        elif view.bar is not None:
            (low, high), unit = view.bar, view.unit or f"calibrated {cfg.kind}, 0 to 1"
        else:
            low, high, unit = -VALUE_LIMIT, VALUE_LIMIT, view.unit
        parts.append(ObservationPart(name, cfg.elements(), low, high, unit, counter))
    return parts


class ObservationReader:
    """Reads the latest values of some signals as one float32 vector, clipped to its bounds.

    :meth:`start` takes the counters' first values; each :meth:`read` after it gives the
    counters' change since the previous read.
    """

    def __init__(self, parts: Sequence[ObservationPart], signals: Sequence[Signal[Any]]) -> None:
        import numpy as np

        self.parts = list(parts)
        self._signals = list(signals)
        self.size = sum(p.size for p in parts)
        self.low = np.array([p.low for p in parts for _ in range(p.size)], dtype=np.float32)
        self.high = np.array([p.high for p in parts for _ in range(p.size)], dtype=np.float32)
        self._counters = [p.counter for p in parts]
        self._last: list[list[float]] = [[] for _ in parts]
        # Each signal with its bounds as Python floats (float32 values, exactly).
        self._plan = [
            (k, signal, part.counter, float(np.float32(part.low)), float(np.float32(part.high)))
            for k, (signal, part) in enumerate(zip(self._signals, self.parts, strict=False))
        ]
        self._np = np

    def _values(self, k: int) -> list[float]:
        value = self._signals[k].value
        if isinstance(value, list | tuple):
            return [float(v) for v in value]
        return [float(value)]

    def start(self) -> None:
        """Take the counters' values now, the base of the first :meth:`read`."""
        self._last = [self._values(k) if c else [] for k, c in enumerate(self._counters)]

    def read(self) -> np.ndarray:
        """The observation now (a new array each time)."""
        # Once per step or control period, so plain list work clipped in Python, then one
        # array: two ufuncs in place cost more than the whole loop (np.clip more again).
        # Clipping the float64 values to the float32 bounds before rounding gives the same
        # float32 as rounding first: the rounding is monotonic and the bounds are float32.
        out: list[float] = []
        append = out.append
        last = self._last
        for k, signal, counter, lo, hi in self._plan:
            value = signal.value
            if counter:
                values = self._values(k)
                for v, w in zip(values, last[k], strict=True):
                    d = v - w
                    append(lo if d < lo else hi if d > hi else d)
                last[k] = values
            elif type(value) is tuple:
                for v in value:
                    append(lo if v < lo else hi if v > hi else v)
            else:
                append(lo if value < lo else hi if value > hi else value)
        return self._np.array(out, dtype=self._np.float32)


class PolicyModel(Protocol):
    """A loaded policy: an observation in, two powers out."""

    input_size: int
    output_size: int

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The ``(left, right)`` powers for ``obs``, each in [-1, 1]."""
        ...


class MlpPolicy:
    """A small ``tanh`` MLP in numpy (see the module docstring for its ``.npz`` form)."""

    def __init__(
        self,
        weights: Sequence[np.ndarray],
        biases: Sequence[np.ndarray],
        *,
        obs_offset: np.ndarray | None = None,
        obs_scale: np.ndarray | None = None,
        inputs: Sequence[str] = (),
        counters: np.ndarray | None = None,
        obs_low: np.ndarray | None = None,
        obs_high: np.ndarray | None = None,
    ) -> None:
        import numpy as np

        if not weights or len(weights) != len(biases):
            raise ValueError("an MLP needs as many biases as weight matrices, at least one")
        self.weights = [np.asarray(w, dtype=np.float64) for w in weights]
        self.biases = [np.asarray(b, dtype=np.float64) for b in biases]
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if w.ndim != 2 or b.shape != (w.shape[0],):
                raise ValueError(f"layer {k}: W{k} {w.shape} and b{k} {b.shape} do not fit")
            if k and w.shape[1] != self.weights[k - 1].shape[0]:
                raise ValueError(
                    f"layer {k}: W{k} takes {w.shape[1]} inputs, W{k - 1} gives "
                    f"{self.weights[k - 1].shape[0]}"
                )
        self.input_size = int(self.weights[0].shape[1])
        self.output_size = int(self.weights[-1].shape[0])
        n = self.input_size
        self.obs_offset = np.zeros(n) if obs_offset is None else np.asarray(obs_offset, float)
        self.obs_scale = np.ones(n) if obs_scale is None else np.asarray(obs_scale, float)
        if self.obs_offset.shape != (n,) or self.obs_scale.shape != (n,):
            raise ValueError(f"obs_offset and obs_scale must have {n} values, as W0 takes")
        self.inputs = tuple(str(name) for name in inputs)
        #: The observation's layout, as the environment it was trained in gave it: which
        #: values are counters' changes, and the bounds they were clipped to.
        self.counters = None if counters is None else np.asarray(counters, dtype=bool)
        self.obs_low = None if obs_low is None else np.asarray(obs_low, dtype=np.float32)
        self.obs_high = None if obs_high is None else np.asarray(obs_high, dtype=np.float32)
        for name in ("counters", "obs_low", "obs_high"):
            given = getattr(self, name)
            if given is not None and given.shape != (n,):
                raise ValueError(f"{name} must have {n} values, as W0 takes")

    def act(self, obs: np.ndarray) -> np.ndarray:
        import numpy as np

        x = (np.asarray(obs, dtype=np.float64) - self.obs_offset) * self.obs_scale
        for w, b in zip(self.weights, self.biases, strict=True):
            x = np.tanh(w @ x + b)
        return x

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of its ``.npz`` file."""
        import numpy as np

        out: dict[str, np.ndarray] = {}
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            out[f"W{k}"], out[f"b{k}"] = w, b
        out["obs_offset"], out["obs_scale"] = self.obs_offset, self.obs_scale
        if self.inputs:
            out["inputs"] = np.array(self.inputs)
        for name in ("counters", "obs_low", "obs_high"):
            given = getattr(self, name)
            if given is not None:
                out[name] = given
        return out


def save_mlp(policy: MlpPolicy, path: str | Path) -> None:
    """Write ``policy`` as an ``.npz`` file that :func:`load_policy` reads."""
    import numpy as np

    with Path(path).open("wb") as f:
        np.savez(f, **policy.arrays())  # type: ignore[arg-type]


class _OnnxPolicy:
    def __init__(self, path: Path) -> None:
        import numpy as np
        import onnxruntime  # type: ignore[import-untyped]

        self._np = np
        self._session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        if len(inputs) != 1 or len(outputs) < 1:
            raise ValueError(f"takes {len(inputs)} inputs: a policy takes one observation")
        shape = list(inputs[0].shape)
        size = shape[-1] if shape else None
        if not isinstance(size, int):
            raise ValueError(f"its input's shape {shape} does not say how many values it takes")
        self._name = inputs[0].name
        self._batched = len(shape) == 2
        self.input_size = size
        out_shape = list(outputs[0].shape)
        last = out_shape[-1] if out_shape else 1
        self.output_size = last if isinstance(last, int) else 2

    def act(self, obs: np.ndarray) -> np.ndarray:
        np = self._np
        x = np.asarray(obs, dtype=np.float32)
        if self._batched:
            x = x.reshape(1, -1)
        out = self._session.run(None, {self._name: x})[0]
        powers = np.clip(np.asarray(out, dtype=np.float64).reshape(-1), -1.0, 1.0)
        return powers  # type: ignore[no-any-return]


def load_policy(path: str | Path) -> PolicyModel:
    """The policy in ``path`` (``.npz`` or ``.onnx``); ValueError with a phrase when it is not
    one (ModuleNotFoundError for an ``.onnx`` without onnxruntime: the ``onnx`` extra)."""
    path = Path(path)
    if path.suffix == ".onnx":
        return _OnnxPolicy(path)
    import numpy as np

    with np.load(path, allow_pickle=False) as data:
        layers = sorted(int(k[1:]) for k in data.files if k.startswith("W") and k[1:].isdigit())
        if not layers or layers != list(range(len(layers))):
            raise ValueError("it has no W0, b0, W1, b1 ... arrays of an MLP")
        weights = [data[f"W{k}"] for k in layers]
        biases = [data[f"b{k}"] for k in layers if f"b{k}" in data.files]
        offset = data["obs_offset"] if "obs_offset" in data.files else None
        scale = data["obs_scale"] if "obs_scale" in data.files else None
        names = [str(s) for s in data["inputs"]] if "inputs" in data.files else []
        layout = {k: data[k] for k in ("counters", "obs_low", "obs_high") if k in data.files}
    return MlpPolicy(weights, biases, obs_offset=offset, obs_scale=scale, inputs=names, **layout)


class PolicyParams(StrictModel):
    file: str = Field(
        description="the trained policy, .npz (a numpy MLP) or .onnx (the onnx extra);"
        " relative to the robot file"
    )


@register("policy")
class Policy(Behaviour[PolicyParams]):
    """Proposes a trained policy's powers every control period (see the module docstring)."""

    Params = PolicyParams
    OPTIONAL_INPUTS = SLOTS
    #: ``params.file`` is a path relative to the robot file.
    FILE_PARAMS: ClassVar[tuple[str, ...]] = ("file",)

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        if not inputs:
            return [
                (
                    ("inputs",),
                    "bind the sensors the policy observes, in its order"
                    " (inputs: {light: light, range: range, encoder: encoder})",
                )
            ]
        assert isinstance(params, PolicyParams)
        path = Path(params.file)
        if not path.is_file():
            return [(("params", "file"), f"no such file '{params.file}': is it spelt right?")]
        try:
            model = load_policy(path)
        except ModuleNotFoundError:
            return [
                (
                    ("params", "file"),
                    f"{path.name} is an ONNX model, which needs onnxruntime:"
                    " pip install 'subsume-robotics[onnx]'",
                )
            ]
        except Exception as exc:  # a damaged file: say so where it is named
            return [(("params", "file"), f"{path.name} is not a policy file: {exc}")]
        size = sum(info.count for info in inputs.values())
        problems: list[tuple[tuple[str | int, ...], str]] = []
        if model.input_size != size:
            given = ", ".join(f"{info.name} {info.count}" for info in inputs.values())
            trained = getattr(model, "inputs", ())
            hint = f" (it was trained on {', '.join(trained)})" if trained else ""
            problems.append(
                (
                    ("params", "file"),
                    f"{path.name} takes {plural(model.input_size, 'input')} but the bound"
                    f" sensors give {size} ({given}){hint}: bind the sensors it was trained"
                    " on, in the same order",
                )
            )
        if model.output_size != 2:
            problems.append(
                (
                    ("params", "file"),
                    f"{path.name} gives {plural(model.output_size, 'output')}; a policy gives"
                    " two, the (left, right) powers",
                )
            )
        return problems

    def setup(self) -> None:
        self.model = load_policy(self.params.file)

    async def run(self) -> None:
        signals = list(self.inputs.values())
        loop = asyncio.get_running_loop()
        # The first input's period is the control period for robot4 (20 Hz): the layer
        # acts at each iteration's instant, before it, as the environment's agent does.
        period = signals[0].period_s
        if not math.isfinite(period) or period <= 0:
            raise ValueError(f"input '{signals[0].name}' has no rate to act at")
        reader = ObservationReader(self._parts(signals), signals)
        reader.start()
        t0 = loop.time()
        act = self.model.act
        k = 0
        while True:
            k += 1
            waiter: asyncio.Future[None] = loop.create_future()
            loop.call_at(t0 + k * period, _wake, waiter)
            await waiter
            left, right = (float(v) for v in act(reader.read())[:2])
            self.propose((min(1.0, max(-1.0, left)), min(1.0, max(-1.0, right))))

    def _parts(self, signals: Sequence[Signal[Any]]) -> list[ObservationPart]:
        """The layout the policy was trained with: its file's counters and bounds, if it
        says (an ``.npz`` from :mod:`subsume.gym` does), else plain unclipped values."""
        counters = getattr(self.model, "counters", None)
        low = getattr(self.model, "obs_low", None)
        high = getattr(self.model, "obs_high", None)
        parts: list[ObservationPart] = []
        at = 0
        for s in signals:
            size = len(_as_list(s.value))
            counter = bool(counters[at]) if counters is not None else False
            lo = float(low[at]) if low is not None else -math.inf
            hi = float(high[at]) if high is not None else math.inf
            parts.append(ObservationPart(s.name, size, lo, hi, "", counter))
            at += size
        return parts


def _wake(waiter: asyncio.Future[None]) -> None:
    if not waiter.done():
        waiter.set_result(None)


def _as_list(value: Any) -> list[Any]:
    return list(value) if isinstance(value, list | tuple) else [value]

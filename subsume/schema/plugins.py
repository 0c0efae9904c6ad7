"""One registry for every kind of plug-in: behaviours, sensor kinds, backends, missions.

Each kind of plug-in has a :class:`Registry` that finds a type by short name, by import path
(``pkg.mod:Class``) or through an entry point of its group, so a third-party package adds a
type exactly the way subsume's own are added. Built-ins are listed here by import path and
imported only when first asked for, so nothing heavy loads at start-up and no built-in
module needs to import this one.

>>> SENSOR_KINDS.resolve("light").__name__
'LightSensorConfig'
>>> sorted(BACKENDS.available())[:4]
['fake', 'firmware', 'serial', 'sim']
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import re
import sys
from collections.abc import Callable, Iterable
from importlib.metadata import entry_points
from pathlib import Path
from typing import TYPE_CHECKING, Generic, TypeVar

from subsume.errors import PluginError
from subsume.text import printable

if TYPE_CHECKING:
    from subsume.schema.backend import BackendConfig
    from subsume.schema.mission import MissionConfig
    from subsume.schema.sensor import SensorConfig

__all__ = [
    "BACKENDS",
    "MISSIONS",
    "SENSOR_KINDS",
    "Registry",
    "import_path",
    "import_plugins",
]

T = TypeVar("T")


class Registry(Generic[T]):
    """Named types of one kind of plug-in.

    ``what`` names the kind in messages ("sensor kind"); ``group`` is the entry-point group
    third-party packages register under; ``builtins`` maps short names to import paths;
    ``check`` accepts a loaded object or says, in a phrase, what it should have been.
    """

    def __init__(
        self,
        what: str,
        group: str,
        builtins: dict[str, str],
        check: Callable[[object], T | None],
        expected: str,
    ) -> None:
        self.what = what
        self.group = group
        self._paths = dict(builtins)
        self._loaded: dict[str, T] = {}
        self._check = check
        self._expected = expected

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator: make a type available under ``name``.

        >>> from subsume.schema.mission import MissionConfig
        >>> @MISSIONS.register("doc_example_idle")
        ... class IdleConfig(MissionConfig):
        ...     def create(self, arena, robot): ...
        """

        def deco(obj: T) -> T:
            known = self._loaded.get(name)
            if known is not None and known is not obj:
                raise PluginError(f"{self.what} '{name}' is registered twice")
            builtin = self._paths.get(name)
            if known is None and builtin is not None and builtin != _path_of(obj):
                raise PluginError(f"{self.what} '{name}' is a built-in name; choose another")
            self._loaded[name] = self._accept(name, obj)
            return obj

        return deco

    def available(self) -> dict[str, str]:
        """Every known short name and where it comes from (an import path)."""
        found = dict(self._paths)
        for name, obj in self._loaded.items():
            found.setdefault(name, _path_of(obj))
        for ep in entry_points(group=self.group):
            found.setdefault(ep.name, ep.value)
        return found

    def resolve(self, name: str) -> T:
        """The type for ``name``: a short name, ``pkg.mod:Class``, or an entry point's name."""
        if name in self._loaded:
            return self._loaded[name]
        if name in self._paths:
            obj = self._accept(name, import_path(self._paths[name], self.what))
            self._loaded[name] = obj
            return obj
        if ":" in name:
            return self._accept(name, import_path(name, self.what))
        for ep in entry_points(group=self.group):
            if ep.name == name:
                try:
                    loaded = ep.load()
                except Exception as exc:
                    raise PluginError(
                        f"entry point '{name}' ({ep.value}) failed to load:"
                        f" {type(exc).__name__}: {exc}"
                    ) from None
                obj = self._accept(name, loaded)
                self._loaded[name] = obj
                return obj
        raise PluginError(self.unknown_message(name))

    def unknown_message(self, name: str) -> str:
        known = sorted(self.available())
        close = difflib.get_close_matches(name, known, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        return f"unknown {self.what} '{name}' (known: {', '.join(known) or 'none'}){hint}"

    def _accept(self, name: str, obj: object) -> T:
        checked = self._check(obj)
        if checked is None:
            raise PluginError(f"'{name}' is not {self._expected}")
        return checked


def _path_of(obj: object) -> str:
    qualname = getattr(obj, "__qualname__", type(obj).__qualname__)
    return f"{getattr(obj, '__module__', '?')}:{qualname}"


def import_path(path: str, what: str = "plug-in") -> object:
    """The object at ``pkg.mod:Attr.Sub``, with one clear sentence when it is not there."""
    module_name, _, attr = path.partition(":")
    if not module_name or not attr or module_name.startswith("."):
        raise PluginError(f"'{path}' is not an import path like pkg.module:Name")
    module = import_module(module_name)
    obj: object = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(f"module '{module_name}' has no attribute '{attr}'") from None
    return obj


def import_module(module_name: str) -> object:
    """Import a user's module, turning every way it can fail into one :class:`PluginError`."""
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise PluginError(f"cannot import module '{module_name}': {exc}") from None
    except SystemExit as exc:
        raise PluginError(f"module '{module_name}' called sys.exit({exc.code}) on import") from None
    except Exception as exc:
        raise PluginError(
            f"module '{module_name}' failed on import: {type(exc).__name__}: {exc}"
        ) from None
    if getattr(module, "__file__", None) is None and hasattr(module, "__path__"):
        # A folder without __init__.py that happens to be on the path: Python imports it as
        # an empty namespace package, and every attribute looked up in it is then "missing".
        where = ", ".join(str(p) for p in module.__path__)
        sys.modules.pop(module_name, None)  # so that the real module can be imported later
        raise PluginError(
            f"'{module_name}' was found only as a folder ({where}), not as a module: is the"
            " folder that holds the module on PYTHONPATH, or is the name a file's?"
        )
    return module


_MODULE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*")


def import_plugins(modules: Iterable[str], base_dir: Path | None = None) -> None:
    """Import the modules a robot file's ``plugins:`` list names, so their types register.

    A module is looked for next to the robot file (``base_dir``) first, then on the path.
    A name must be a dotted module name: ``.x.y`` would become the absolute path ``/x/y.py``.
    """
    for name in modules:
        if not _MODULE_NAME.fullmatch(name):
            raise PluginError(
                f"'{printable(name)}' is not a module name: give a dotted Python name"
                " (my_behaviours, my_pkg.behaviours), no leading dot, slash or file suffix"
            )
        if base_dir is not None:
            candidate = base_dir / (name.replace(".", "/") + ".py")
            if candidate.is_file() and name not in sys.modules:
                _import_file(name, candidate)
                continue
        import_module(name)


def _import_file(name: str, path: Path) -> None:
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - only for odd loaders
        raise PluginError(f"cannot import plug-in file {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except SystemExit as exc:
        del sys.modules[name]
        raise PluginError(f"plug-in {path} called sys.exit({exc.code}) on import") from None
    except Exception as exc:
        del sys.modules[name]
        raise PluginError(f"plug-in {path} failed on import: {type(exc).__name__}: {exc}") from None


def _sensor_type(obj: object) -> type[SensorConfig] | None:
    from subsume.schema.sensor import SensorConfig

    return obj if isinstance(obj, type) and issubclass(obj, SensorConfig) else None


def _backend_type(obj: object) -> type[BackendConfig] | None:
    from subsume.schema.backend import BackendConfig

    return obj if isinstance(obj, type) and issubclass(obj, BackendConfig) else None


def _mission_type(obj: object) -> type[MissionConfig] | None:
    from subsume.schema.mission import MissionConfig

    return obj if isinstance(obj, type) and issubclass(obj, MissionConfig) else None


SENSOR_KINDS: Registry[type[SensorConfig]] = Registry(
    "sensor kind",
    "subsume.sensors",
    {
        "light": "subsume.sensors.light:LightSensorConfig",
        "rangefinder": "subsume.sensors.rangefinder:RangefinderConfig",
        "wheel_encoder": "subsume.sensors.wheel_encoder:WheelEncoderConfig",
        "bump": "subsume.sensors.bump:BumpSensorConfig",
        "sonar": "subsume.sensors.sonar:SonarConfig",
        "line": "subsume.sensors.line:LineSensorConfig",
        "heading": "subsume.sensors.heading:HeadingConfig",
        "odometry": "subsume.sensors.odometry:OdometryConfig",
    },
    _sensor_type,
    "a subsume SensorConfig subclass",
)

BACKENDS: Registry[type[BackendConfig]] = Registry(
    "backend",
    "subsume.backends",
    {
        "sim": "subsume.backends.sim.config:SimBackendConfig",
        "serial": "subsume.backends.serial.config:SerialBackendConfig",
        "fake": "subsume.backends.fake:FakeBackendConfig",
        "firmware": "subsume.backends.firmware.config:FirmwareBackendConfig",
        "ros2": "subsume.backends.ros2.config:Ros2BackendConfig",
    },
    _backend_type,
    "a subsume BackendConfig subclass",
)

MISSIONS: Registry[type[MissionConfig]] = Registry(
    "mission",
    "subsume.missions",
    {
        "lamps": "subsume.missions.lamps:LampsMissionConfig",
        "explore": "subsume.missions.explore:ExploreMissionConfig",
        "course": "subsume.missions.course:CourseMissionConfig",
        "none": "subsume.missions.base:NoMissionConfig",
    },
    _mission_type,
    "a subsume MissionConfig subclass",
)

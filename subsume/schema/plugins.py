"""One registry for every kind of plug-in: behaviours, sensor kinds, backends, missions.

Each kind of plug-in has a :class:`Registry` that finds a type by short name, by import path
(``pkg.mod:Class``) or through an entry point of its group, so a third-party package adds a
type exactly the way subsume's own are added. Built-ins are listed here by import path and
imported only when first asked for, so nothing heavy loads at start-up and no built-in
module needs to import this one.

>>> SENSOR_KINDS.resolve("light").__name__
'LightSensorConfig'
>>> {"fake", "firmware", "serial", "sim"} <= set(BACKENDS.available())
True
"""

from __future__ import annotations

import contextlib
import difflib
import importlib
import importlib.util
import logging
import re
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from importlib.metadata import EntryPoint, distributions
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
    "stray_threads",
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
        self._unclaimed: set[str] = set()  # built-ins no entry point also claims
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
        for ep in _group(self.group):
            found.setdefault(ep.name, ep.value)
        return found

    def resolve(self, name: str) -> T:
        """The type for ``name``: a short name, ``pkg.mod:Class``, or an entry point's name.

        A name two installed packages give, or a package gives a built-in's name, is refused
        with both named: which one would win depends on the order of the path.
        """
        path = self._paths.get(name)
        if path is not None and name not in self._unclaimed:
            # Asked even when the built-in is loaded (importing subsume.behaviours registers
            # them all), once per name.
            claims = [ep for ep in self._entry_points(name) if ep.value != path]
            if claims:
                ep = claims[0]
                raise PluginError(
                    f"{self.what} '{name}' is a built-in ({path}), and the package"
                    f" '{_dist_name(ep)}' gives one of the same name ({ep.value}) in its"
                    f" '{self.group}' entry points: rename that entry point, or uninstall"
                    " the package"
                )
            self._unclaimed.add(name)
        if name in self._loaded:
            return self._loaded[name]
        if path is not None:
            obj = self._accept(name, import_path(path))
            self._loaded[name] = obj
            return obj
        if ":" in name:
            return self._accept(name, import_path(name))
        claims = self._entry_points(name)
        if len(claims) > 1:
            both = " and ".join(f"'{_dist_name(ep)}' ({ep.value})" for ep in claims)
            raise PluginError(
                f"two packages give the {self.what} '{name}': {both}; uninstall one, or"
                " rename its entry point"
            )
        for ep in claims:
            obj = self._accept(name, _load_entry_point(ep))
            self._loaded[name] = obj
            return obj
        raise PluginError(self.unknown_message(name))

    def _entry_points(self, name: str) -> list[EntryPoint]:
        """This group's entry points called ``name``, one per target (a package found twice
        on the path is one claim)."""
        found: dict[str, EntryPoint] = {}
        for ep in _group(self.group):
            if ep.name == name:
                found.setdefault(ep.value, ep)
        return list(found.values())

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


#: Every entry point, read once per state of ``sys.path`` (a scan of the installed packages
#: takes about 10 ms; a robot file names a dozen types).
_ENTRY_POINTS: dict[tuple[str, ...], dict[str, list[EntryPoint]]] = {}


def _group(group: str) -> list[EntryPoint]:
    key = tuple(sys.path)
    groups = _ENTRY_POINTS.get(key)
    if groups is None:
        _ENTRY_POINTS.clear()
        groups = _ENTRY_POINTS[key] = {}
        seen: set[str] = set()
        for dist in distributions():
            # As entry_points() does: a package found twice on the path counts once.
            project = re.sub(r"[-_.]+", "-", str(dist.metadata["Name"] or "")).lower()
            if project in seen:
                continue
            seen.add(project)
            for ep in dist.entry_points:
                groups.setdefault(ep.group, []).append(ep)
    return groups.get(group, [])


def _dist_name(ep: EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    return str(dist.name) if dist is not None else "?"


def _load_entry_point(ep: EntryPoint) -> object:
    where = f"entry point '{ep.name}' ({ep.value}) of the package '{_dist_name(ep)}'"
    try:
        import_module(ep.module)  # every way an import fails, as one sentence
    except PluginError as exc:
        raise PluginError(f"{where}: {exc}") from None
    try:
        return ep.load()
    except Exception as exc:
        raise PluginError(f"{where} failed to load: {type(exc).__name__}: {exc}") from None


def _path_of(obj: object) -> str:
    qualname = getattr(obj, "__qualname__", type(obj).__qualname__)
    return f"{getattr(obj, '__module__', '?')}:{qualname}"


def import_path(path: str) -> object:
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
        with _importing(f"module '{module_name}'"):
            module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise PluginError(f"cannot import module '{module_name}': {exc}") from None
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


#: After this many seconds of importing one module, say which (an import that loops or
#: waits forever cannot be stopped from inside the process; Ctrl-C still can).
SLOW_IMPORT_S = 10.0
_STRAY: list[threading.Thread] = []
_log = logging.getLogger("subsume")


@contextlib.contextmanager
def _importing(what: str) -> Iterator[None]:
    """Run a plug-in's import: what it raises (any ``BaseException`` but Ctrl-C) becomes a
    :class:`PluginError` naming ``what``, and so does a thread it leaves that is not a daemon
    (the process could never end)."""
    before = set(threading.enumerate())
    slow = threading.Timer(
        SLOW_IMPORT_S,
        lambda: _log.warning(
            "still importing %s after %g s: does it loop or wait at import? (Ctrl-C stops it)",
            printable(what),
            SLOW_IMPORT_S,
        ),
    )
    slow.daemon = True
    slow.start()
    try:
        yield
    except (ModuleNotFoundError, PluginError, KeyboardInterrupt):
        raise
    except SystemExit as exc:
        raise PluginError(f"{what} called sys.exit({exc.code!r}) on import") from None
    except BaseException as exc:  # a plug-in's own BaseException subclass, too
        raise PluginError(f"{what} failed on import: {type(exc).__name__}: {exc}") from None
    finally:
        slow.cancel()
    left = [t for t in threading.enumerate() if t not in before and _stray(t)]
    if left:
        _STRAY.extend(left)
        raise PluginError(
            f"{what} started a thread that is not a daemon ('{printable(left[0].name)}') on"
            " import, so the process could never end: give it daemon=True, or start it"
            " in the behaviour's run()"
        )


def _stray(t: threading.Thread) -> bool:
    if t.daemon or not t.is_alive():
        return False
    # An executor's worker (a reload parses in one) is joined by the executor, not leaked.
    target = getattr(t, "_target", None)
    return getattr(target, "__module__", "") != "concurrent.futures.thread"


def stray_threads() -> list[threading.Thread]:
    """Threads a plug-in's import left running that keep the process from ending."""
    return [t for t in _STRAY if t.is_alive()]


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
            if candidate.is_file():
                _refuse_shadowed(name, candidate)
                if name not in sys.modules:
                    _import_file(name, candidate)
                    continue
        import_module(name)


def _refuse_shadowed(name: str, path: Path) -> None:
    """A plug-in file whose name is a module's already (``signal.py``) is one of the two,
    and which depends on what was imported first: refuse it."""
    top = name.partition(".")[0]
    rename = f"rename the file (and this entry), e.g. to {top}_plugin.py"
    if top in sys.stdlib_module_names:
        raise PluginError(
            f"'{top}' is a module of Python's standard library, which is imported instead of"
            f" the plug-in file {printable(str(path))}: {rename}"
        )
    loaded = sys.modules.get(name)
    if loaded is not None:
        origin = getattr(loaded, "__file__", None)
        if origin is None or not _same_file(Path(origin), path):
            raise PluginError(
                f"a module '{name}' is imported already (from {printable(str(origin))}),"
                f" not the plug-in file {printable(str(path))}: {rename}"
            )
        return
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin not in (None, "built-in", "frozen"):
        origin = Path(spec.origin)
        if not origin.resolve().is_relative_to(path.parent.resolve()):
            raise PluginError(
                f"'{top}' is an installed module ({printable(str(origin))}), which the plug-in"
                f" file {printable(str(path))} would hide from every other user: {rename}"
            )


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.samefile(b)
    except OSError:
        return False


def _import_file(name: str, path: Path) -> None:
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - only for odd loaders
        raise PluginError(f"cannot import plug-in file {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        with _importing(f"plug-in {printable(str(path))}"):
            spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise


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
        "velocity_command": "subsume.backends.ros2.nav:VelocityCommandConfig",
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
        "gpio": "subsume.backends.gpio.config:GpioBackendConfig",
        "firmata": "subsume.backends.firmata.config:FirmataBackendConfig",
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

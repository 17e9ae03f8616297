"""The controller registry: the built-in squeeze controllers and plugins from other packages.

A package adds a squeeze controller by declaring an entry point in the group
``seagrip.controllers`` (python-can's third-party interfaces work the same way)::

    [project.entry-points."seagrip.controllers"]
    pd_squeeze = "pd_squeeze:make_controller"

The entry point's name is the controller's name (:data:`~seagrip.controllers.vocabulary.
CONTROLLER_NAME`, not a built-in name); its object is a factory
``factory(params: GripperParams, config: Mapping[str, Any]) -> HandController`` where ``config``
is the ``[grasp.<name>]`` table of a scenario file or of seagripd's config (``{}`` when there is
none; its ``tune`` sub-table, the tuner's bounds, is left out).

* Discovery reads the installed distributions' metadata only; a plugin's module is imported the
  first time its controller is asked for (:meth:`ControllerRegistry.load`), or all at once by
  :meth:`ControllerRegistry.load_all` (seagripd does that at start: no import in the loop).
* A plugin that cannot be used (its import fails, its object is not callable, its name is
  invalid, reserved or taken twice) is reported by name with its origin and the reason, and
  skipped; the others still load.
* :meth:`ControllerRegistry.describe` is what ``info`` lists: every controller with its origin,
  ``built-in`` or the distribution (name and version) that provides it.

The built-ins (``mimo``, ``torque_ratio``) are listed here but built by the grasp sequencer: both
take the request's torque, ratio and grasp type and the sequencer's calibration, which the plugin
contract does not carry.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import importlib.metadata
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from .base import HandController
from .errors import ConfigError, RequestRejected, SeagripError
from .params import GripperParams
from .vocabulary import GRASP_CONTROLLERS, Code, plugin_name_problem, shown

GROUP = "seagrip.controllers"
BUILTIN = "built-in"
TUNE_KEY = "tune"  # the sub-table of [grasp.<name>] that holds seagrip tune's bounds

Factory = Callable[[GripperParams, Mapping[str, Any]], HandController]


class ControllerError(SeagripError):
    """A plugin controller failed: to load, to be built, or during a tick (its name first).

    On the wire it is the code ``controller_error``, of a refused grasp or of a fault."""

    code = Code.CONTROLLER_ERROR.value

    def __init__(self, name: str, message: str):
        self.name = name
        self.reason = message
        super().__init__(f"controller {name!r}: {message}")

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.name, self.reason))


@dataclass(frozen=True)
class ControllerInfo:
    """One controller as ``info`` lists it.

    origin: ``built-in`` or ``<distribution> <version>``; target: the entry point's
    ``module:attr`` (empty for built-ins); error: why it cannot be used, ``None`` if it can."""

    name: str
    origin: str
    target: str = ""
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def builtin(self) -> bool:
        return self.origin == BUILTIN

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "origin": self.origin, "ok": self.ok}
        if self.target:
            out["entry_point"] = self.target
        if self.error is not None:
            out["error"] = self.error
        return out


class ControllerRegistry:
    """The controllers of one environment: the built-ins and the entry points of
    :data:`GROUP` (``entry_points``: given, for tests; default: the installed distributions').

    Not thread-safe; load plugins from one thread (seagripd: at start)."""

    def __init__(self, entry_points: Iterable[importlib.metadata.EntryPoint] | None = None):
        if entry_points is None:
            entry_points = importlib.metadata.entry_points(group=GROUP)
        self._info: dict[str, ControllerInfo] = {
            c.value: ControllerInfo(c.value, BUILTIN) for c in GRASP_CONTROLLERS
        }
        self._points: dict[str, importlib.metadata.EntryPoint] = {}
        self._factories: dict[str, Factory] = {}
        by_name: dict[str, list[importlib.metadata.EntryPoint]] = {}
        for ep in entry_points:
            by_name.setdefault(ep.name, []).append(ep)
        for name in sorted(by_name):
            points = by_name[name]
            origins = sorted({_origin(ep) for ep in points})
            problem = plugin_name_problem(name)
            if problem is None and len(points) > 1:
                problem = f"registered more than once ({', '.join(origins)})"
            if problem is not None:
                key = name if name not in self._info else f"{name} ({origins[0]})"
                self._info[key] = ControllerInfo(name, ", ".join(origins), points[0].value, problem)
                continue
            self._points[name] = points[0]
            self._info[name] = ControllerInfo(name, origins[0], points[0].value)

    # --- what is there ------------------------------------------------------------------------
    def controllers(self) -> list[ControllerInfo]:
        """Every controller, built-ins first, then the plugins by name (broken ones included)."""
        return list(self._info.values())

    def describe(self) -> list[dict[str, Any]]:
        """What ``info`` shows: :meth:`ControllerInfo.describe` of every controller."""
        return [c.describe() for c in self._info.values()]

    def names(self) -> tuple[str, ...]:
        """The controllers a grasp may name: the built-ins and the plugins not known broken."""
        return tuple(c.name for k, c in self._info.items() if c.ok and k == c.name)

    def broken(self) -> list[ControllerInfo]:
        """The plugins that cannot be used, with why."""
        return [c for c in self._info.values() if not c.ok]

    def is_plugin(self, name: str) -> bool:
        """``name`` is a discovered plugin (usable or not)."""
        info = self._info.get(name)
        return info is not None and not info.builtin

    def fingerprint(self) -> str:
        """The installed plugins (usable or not) and their distributions, one string: what a
        Ray node must match. It does not depend on what was loaded."""
        return "; ".join(f"{c.name}={c.origin}" for c in self._info.values() if not c.builtin)

    # --- loading ------------------------------------------------------------------------------
    def load(self, name: str) -> Factory:
        """The factory of plugin ``name``, its module imported on first use.

        Raises :class:`ConfigError` (field ``controller``) for a name that is no installed
        plugin, :class:`ControllerError` for one that fails to load (then listed broken)."""
        factory = self._factories.get(name)
        if factory is not None:
            return factory
        info = self._info.get(name)
        if info is None or info.builtin:
            raise ConfigError("controller", self.unknown(name))
        if info.error is not None:
            raise ControllerError(name, f"({info.origin}) cannot be used: {info.error}")
        try:
            factory = self._points[name].load()
        except Exception as exc:  # noqa: BLE001 - whatever the plugin's import raises
            return self._broken(name, f"import failed: {type(exc).__name__}: {exc}")
        if not callable(factory):
            return self._broken(name, f"{info.target} is not callable (a factory is expected)")
        self._factories[name] = factory
        return factory

    def load_all(self) -> list[ControllerInfo]:
        """Import every plugin now; returns the broken ones (reported, not raised)."""
        for name in list(self._points):
            with contextlib.suppress(ControllerError):
                self.load(name)
        return self.broken()

    def _broken(self, name: str, why: str) -> Factory:
        info = self._info[name]
        self._info[name] = ControllerInfo(info.name, info.origin, info.target, why)
        raise ControllerError(name, f"({info.origin}) {why}")

    def create(self, name: str, params: GripperParams, config: Mapping[str, Any]) -> HandController:
        """A new controller of plugin ``name`` from its factory. Raises :class:`ControllerError`
        when the factory raises or returns no controller, :class:`ConfigError` when it refuses
        ``config`` with one (renamed ``grasp.<name>.<field>``)."""
        factory = self.load(name)
        given = {k: v for k, v in config.items() if k != TUNE_KEY}
        try:
            controller = factory(params, given)
        except ConfigError as exc:
            raise exc.renamed(f"grasp.{name}.{exc.field}") from None
        except Exception as exc:  # noqa: BLE001 - the plugin's failure, reported as its own
            raise ControllerError(name, f"factory raised {type(exc).__name__}: {exc}") from exc
        missing = [m for m in ("reset", "step") if not callable(getattr(controller, m, None))]
        if missing:
            raise ControllerError(
                name,
                f"factory returned {type(controller).__name__}, not a HandController "
                f"(no {' or '.join(missing)})",
            )
        return controller

    # --- checks -------------------------------------------------------------------------------
    def unknown(self, name: object) -> str:
        """The message for a controller name that is not installed."""
        return f"{shown(name)} is not one of {', '.join(self.names())}"

    def check_grasp(self, name: str) -> None:
        """Refuse a grasp naming an unknown or broken plugin (:class:`RequestRejected`, field
        ``controller``: ``out_of_range``, or ``controller_error`` for a broken one)."""
        info = self._info.get(name)
        if info is None:
            raise RequestRejected(
                Code.OUT_OF_RANGE, f"controller: {self.unknown(name)}", "controller"
            )
        if info.error is not None:
            raise RequestRejected(
                Code.CONTROLLER_ERROR,
                f"controller: {name!r} ({info.origin}) cannot be used: {info.error}",
                "controller",
            )

    def split_tables(
        self, section: Mapping[str, Any], known: Iterable[str]
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """A ``[grasp]`` section split into its own keys and the ``[grasp.<plugin>]`` tables.

        A table under a name that is neither a key of ``known`` nor a discovered plugin is
        refused (:class:`ConfigError` naming ``grasp.<name>``); other unknown keys stay for the
        caller's own check."""
        known = set(known)
        own: dict[str, Any] = {}
        tables: dict[str, dict[str, Any]] = {}
        for key, value in section.items():
            if key in known or not isinstance(value, Mapping):
                own[key] = value
            elif self.is_plugin(key):
                tables[key] = _plain_table(value, f"grasp.{key}")
            else:
                plugins = [c.name for c in self._info.values() if not c.builtin] or ["none"]
                raise ConfigError(
                    f"grasp.{key}",
                    f"unknown table; valid: {sorted(known)} or a plugin controller's table "
                    f"(installed: {', '.join(plugins)})",
                )
        return own, tables


def fingerprint_difference(here: str, there: str) -> str:
    """What differs between two :meth:`ControllerRegistry.fingerprint` strings, in words:
    ``plugin 'x' (dist 1.0) is not installed there``, ``... is dist 0.9 there``, ..."""

    def parse(text: str) -> dict[str, str]:
        pairs = (item.partition("=") for item in text.split("; ") if item)
        return {name: origin for name, _, origin in pairs}

    mine, theirs = parse(here), parse(there)
    out = []
    for name, origin in mine.items():
        if name not in theirs:
            out.append(f"plugin {name!r} ({origin}) is not installed there")
        elif theirs[name] != origin:
            out.append(f"plugin {name!r} is {origin} here, {theirs[name]} there")
    out += [
        f"plugin {n!r} ({o}) is installed there only" for n, o in theirs.items() if n not in mine
    ]
    return "; ".join(out)


def _plain_table(table: Mapping[str, Any], where: str) -> dict[str, Any]:
    """A config table as a plain dict (sub-tables too), its keys checked to be strings."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        if not isinstance(key, str):
            raise ConfigError(where, f"keys must be strings, got {shown(key)}")
        out[key] = _plain_table(value, f"{where}.{key}") if isinstance(value, Mapping) else value
    return out


def _origin(ep: importlib.metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return f"module {ep.module}"
    return f"{dist.metadata['Name']} {dist.version}"


@functools.cache
def default_registry() -> ControllerRegistry:
    """The registry of this process's installed distributions, discovered on first use.

    Every seagrip component asks this one, so a plugin is imported at most once per process
    (seagripd, the trial workers and the tuner each have their own). :func:`rediscover` reads
    the installed distributions again (after installing a plugin into a running process)."""
    return ControllerRegistry()


def rediscover() -> ControllerRegistry:
    """Forget the default registry and discover the installed plugins again."""
    importlib.invalidate_caches()
    default_registry.cache_clear()
    return default_registry()


__all__ = [
    "BUILTIN",
    "GROUP",
    "ControllerError",
    "ControllerInfo",
    "ControllerRegistry",
    "Factory",
    "default_registry",
    "fingerprint_difference",
    "rediscover",
]

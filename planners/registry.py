"""The planner registry: build planners by name, list them, discover plugins.

Built-in planners are listed here by import path; every other planner,
roverbench's own learned ones included, joins through the entry-point group
``roverbench.planners`` exactly as a third-party package would::

    [project.entry-points."roverbench.planners"]
    greedy = "my_package.greedy:GreedyPlanner"

Nothing is imported until a planner is asked for, so listing names is cheap;
a plugin that fails to import is reported, not fatal.  A class that imports
but cannot run here (a missing optional library) says why through an optional
classmethod ``unavailable_reason() -> str`` ('' when it can run).
"""

from __future__ import annotations

import difflib
import importlib
import re
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from .base import Planner

ENTRY_POINT_GROUP = "roverbench.planners"

_BUILTIN = {
    "dijkstra": "planners.dijkstra:DijkstraPlanner",
    "astar": "planners.astar:AStarPlanner",
    "jps": "planners.jps:JumpPointPlanner",
    "dstar_lite": "planners.dstar_lite:DStarLitePlanner",
    "theta_star": "planners.theta_star:ThetaStarPlanner",
    "rrtstar": "planners.ompl.planners:RRTStarPlanner",
    "informed_rrtstar": "planners.ompl.planners:InformedRRTStarPlanner",
    "bitstar": "planners.ompl.planners:BITStarPlanner",
    "prmstar": "planners.ompl.planners:PRMStarPlanner",
    "fmt": "planners.ompl.planners:FMTStarPlanner",
    "rrtconnect": "planners.ompl.planners:RRTConnectPlanner",
}


class UnknownPlannerError(KeyError):
    """No planner of that name; the message lists close matches."""

    def __str__(self) -> str:
        return str(self.args[0])


class PlannerLoadError(UnknownPlannerError):
    """Registered, but its class cannot be loaded (a plugin whose import fails, a target that is no Planner).

    To every caller but the listing it is as unavailable as an unknown name;
    the message says which registration failed and why.
    """


class UnknownParameterError(TypeError):
    """The planner takes no parameter of that name; the message lists those it takes."""


@dataclass(frozen=True)
class PlannerInfo:
    """What ``available()`` says about one registered planner."""

    name: str
    target: str
    source: str
    tags: frozenset[str] = frozenset()
    description: str = ""
    error: str = ""  # why the planner cannot be loaded or run here, if it cannot


_extra: dict[str, tuple[str | type[Planner], str]] = {}


#: What a planner name may look like: it must survive the command line's ``name:key=value,...`` syntax.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def register(name: str, target: str | type[Planner], *, replace: bool = False) -> None:
    """Register a planner class (or a ``"module:Class"`` path, imported when first asked for) in this process."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise ValueError(f"planner name {name!r}: use letters, digits, '_', '-' and '.', starting with a letter or digit")
    if isinstance(target, str):
        module_name, colon, attribute = target.partition(":")
        if not (colon and module_name and attribute):
            raise ValueError(f"planner {name!r}: target {target!r} must be a 'module:Class' path")
    elif not (isinstance(target, type) and issubclass(target, Planner)):
        raise TypeError(f"planner {name!r}: {target!r} is not a planners.Planner subclass")
    if not replace and name in _targets():
        raise ValueError(f"a planner named {name!r} is already registered; pass replace=True to override it")
    _extra[name] = (target, "registered")


def unregister(name: str) -> None:
    """Undo :func:`register` for ``name``; built-in and plugin planners cannot be removed.

    If ``register(..., replace=True)`` shadowed a built-in or plugin planner, that one is visible again.
    """
    if name not in _extra:
        origin = _targets().get(name, (None, "unknown"))[1]
        raise ValueError(f"planner {name!r} was not registered in this process ({origin}); only those can be unregistered")
    del _extra[name]


def _targets() -> dict[str, tuple[str | type[Planner], str]]:
    targets: dict[str, tuple[str | type[Planner], str]] = {name: (path, "builtin") for name, path in _BUILTIN.items()}
    for point in entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(point.dist, "name", None) or "?"
        targets.setdefault(point.name, (point.value, f"plugin ({dist})"))
    targets.update(_extra)
    return targets


def _load(name: str, target: str | type[Planner]) -> type[Planner]:
    """The class at ``target``; any failure to import or find it is a :class:`PlannerLoadError`."""
    if isinstance(target, str):
        module_name, _, attribute = target.partition(":")
        try:
            cls = importlib.import_module(module_name)
            for part in attribute.split("."):
                cls = getattr(cls, part)
        except Exception as error:  # a plugin's import can fail in any way its module's top level can
            raise PlannerLoadError(f"planner {name!r} ({target}) cannot be loaded: {type(error).__name__}: {error}") from error
    else:
        cls = target
    if not (isinstance(cls, type) and issubclass(cls, Planner)):
        raise PlannerLoadError(f"planner {name!r} points to {cls!r}, which is not a planners.Planner subclass")
    return cls


def planner_class(name: str) -> type[Planner]:
    """The class registered as ``name``; unknown names fail with close matches."""
    if not isinstance(name, str):
        raise TypeError(f"a planner name is a string; got {name!r}")
    targets = _targets()
    if name not in targets:
        close = difflib.get_close_matches(name, list(targets), n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(close)}?" if close else f"; available: {', '.join(sorted(targets))}"
        raise UnknownPlannerError(f"unknown planner {name!r}{hint}")
    return _load(name, targets[name][0])


def make(name: str, **params: Any) -> Planner:
    """Build the planner registered as ``name`` with keyword hyperparameters."""
    cls = planner_class(name)
    accepted = cls.param_names()
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        takes = f"it takes {', '.join(accepted)}" if accepted else "it takes no parameters"
        raise UnknownParameterError(f"planner {name!r} has no parameter {', '.join(map(repr, unknown))}; {takes}")
    return cls(**params)


def available() -> dict[str, PlannerInfo]:
    """Every registered planner with its tags, loaded to read them."""
    infos = {}
    for name, (target, source) in sorted(_targets().items()):
        shown = target if isinstance(target, str) else f"{target.__module__}:{target.__qualname__}"
        try:
            cls = _load(name, target)
        except PlannerLoadError as error:  # a broken plugin must not break the listing
            infos[name] = PlannerInfo(name, shown, source, error=str(error))
            continue
        try:
            reason = cls.unavailable_reason() if hasattr(cls, "unavailable_reason") else ""
        except Exception as error:  # its own check of what it needs failed: that is its reason
            reason = f"unavailable_reason() raised {type(error).__name__}: {error}"
        infos[name] = PlannerInfo(name, shown, source, frozenset(cls.tags), cls.description, error=reason)
    return infos

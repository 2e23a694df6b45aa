"""Planner specifications on the command line: ``astar,rrtstar:range=2,goal_bias=0.1,dijkstra``.

Planners are separated by commas; ``name:key=value`` gives a planner
keyword parameters, and a comma-separated item with ``=`` but no planner name
continues the parameters of the planner before it.  Values read as JSON
numbers, ``true``/``false``, ``none``, or else as strings.

Every planner is looked up through the registry (``planners.make``) and built
once here, which validates its name and parameters before any work starts;
the constructor does no work, so this is cheap.  Workers receive the class's
import path and the parameters, so planners registered in-process or by
plugin reach them the same way.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import planners


class PlannerSpecError(ValueError):
    """A planner list that cannot be parsed or names a planner that cannot be built."""


@dataclass(frozen=True)
class PlannerSpec:
    """One planner configuration of a run."""

    name: str
    params: dict = field(default_factory=dict)
    target: str = ""
    tags: frozenset[str] = frozenset()
    description: str = ""
    #: a short name for tables in place of the parameters (``compare reproduce`` names its trained weights so)
    alias: str = ""

    @property
    def label(self) -> str:
        """The name shown in tables: the alias, else the planner name plus its parameters, if any."""
        if self.alias:
            return self.alias
        if not self.params:
            return self.name
        return self.name + ":" + ",".join(f"{k}={_show(v)}" for k, v in sorted(self.params.items()))

    @property
    def params_json(self) -> str:
        return json.dumps(self.params, sort_keys=True)


def _show(value: object) -> str:
    return json.dumps(value) if not isinstance(value, str) else value


def _value(text: str) -> object:
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    if lowered in ("none", "null"):
        return None
    try:
        number = json.loads(text)
    except ValueError:
        return text
    return number if isinstance(number, (int, float)) else text


def _parameter(item: str, planner: str) -> tuple[str, object]:
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key.isidentifier():
        raise PlannerSpecError(f"planner {planner!r}: parameter {item!r} must look like name=value")
    return key, _value(value.strip())


def parse_planners(text: str) -> list[tuple[str, dict]]:
    """Split a planner list into (name, parameters) pairs, in order."""
    entries: list[tuple[str, dict]] = []
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            raise PlannerSpecError(f"empty entry in the planner list {text!r}")
        if "=" in item and ":" not in item.partition("=")[0]:
            if not entries:
                raise PlannerSpecError(f"parameter {item!r} comes before any planner name in {text!r}")
            key, value = _parameter(item, entries[-1][0])
            entries[-1][1][key] = value
            continue
        name, _, rest = item.partition(":")
        name = name.strip()
        if not name:
            raise PlannerSpecError(f"planner entry {item!r} has no name")
        params: dict = {}
        if rest.strip():
            key, value = _parameter(rest, name)
            params[key] = value
        elif ":" in item:
            raise PlannerSpecError(f"planner {name!r}: nothing follows ':'; write {name}:name=value")
        entries.append((name, params))
    return entries


def resolve(name: str, params: dict, device: str | None = None) -> PlannerSpec:
    """Build the planner once through the registry; bad names and parameters fail here.

    ``device`` is passed to planners that take a ``device`` parameter, unless
    the planner's own parameters already set it.
    """
    cls = planners.planner_class(name)  # UnknownPlannerError lists close matches
    accepted = cls.param_names()
    params = dict(params)
    if device is not None and "device" in accepted and "device" not in params:
        params["device"] = device
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        takes = f"it takes {', '.join(accepted)}" if accepted else "it takes no parameters"
        raise PlannerSpecError(f"planner {name!r} has no parameter {', '.join(map(repr, unknown))}; {takes}")
    try:
        planners.make(name, **params)
    except (TypeError, ValueError) as error:
        raise PlannerSpecError(f"planner {name!r}: {error}") from None
    return PlannerSpec(name, params, f"{cls.__module__}:{cls.__qualname__}", frozenset(cls.tags), cls.description)


def resolve_all(text: str, device: str | None = None) -> list[PlannerSpec]:
    """Parse and resolve a planner list; the same configuration twice is an error."""
    specs = [resolve(name, params, device) for name, params in parse_planners(text)]
    seen: set[str] = set()
    for spec in specs:
        if spec.label in seen:
            raise PlannerSpecError(f"planner {spec.label!r} is listed twice")
        seen.add(spec.label)
    return specs

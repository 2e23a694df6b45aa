"""Planner lists on the command line: ``astar,rrtstar:range=2,goal_bias=0.1,dijkstra``.

Planners are separated by commas; ``name:key=value`` gives a planner
keyword parameters, and a comma-separated item with ``=`` but no planner name
continues the parameters of the planner before it.  Values read as JSON
numbers, ``true``/``false``, ``none``, or else as strings.

This module holds only that syntax: each entry becomes a
:class:`planners.PlannerSpec` through :func:`planners.spec`, which validates
the name and the parameters before any work starts.
"""

from __future__ import annotations

import json

import planners


class PlannerSpecError(planners.PlannerConfigError):
    """A planner list that cannot be parsed (or that lists one configuration twice)."""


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
            _add_parameter(entries[-1], _parameter(item, entries[-1][0]))
            continue
        name, _, rest = item.partition(":")
        name = name.strip()
        if not name:
            raise PlannerSpecError(f"planner entry {item!r} has no name")
        entries.append((name, {}))
        if rest.strip():
            _add_parameter(entries[-1], _parameter(rest, name))
        elif ":" in item:
            raise PlannerSpecError(f"planner {name!r}: nothing follows ':'; write {name}:name=value")
    return entries


def _add_parameter(entry: tuple[str, dict], parameter: tuple[str, object]) -> None:
    """Give a planner entry one more parameter; one given twice would silently keep only its last value."""
    (name, params), (key, value) = entry, parameter
    if key in params:
        raise PlannerSpecError(f"planner {name!r}: parameter {key!r} is given twice")
    params[key] = value


def resolve_all(text: str) -> list[planners.PlannerSpec]:
    """Parse a planner list and validate every entry; the same configuration twice is an error."""
    specs = [planners.spec(name, **params) for name, params in parse_planners(text)]
    for index, spec in enumerate(specs):
        same = next((earlier for earlier in specs[:index] if (earlier.name, earlier.params) == (spec.name, spec.params)), None)
        if same is not None:  # equal parameters under another spelling (2 and 2.0) are the same configuration
            twice = repr(spec.label) if same.label == spec.label else f"{spec.label!r} (the same as {same.label!r})"
            raise PlannerSpecError(f"planner {twice} is listed twice")
    return specs

"""Planner configurations: a registered name plus hyperparameters, validated once, buildable anywhere.

A :class:`PlannerSpec` is what an experiment records about a planner (the
idea of Gymnasium's ``EnvSpec``): the registry name, the keyword
hyperparameters, the class's import path, its tags and description.
:func:`spec` makes one by building the planner once, so a bad name or a bad
value (``range=-1``, a missing weights file) fails before any work starts.
:meth:`PlannerSpec.build` constructs the planner from the import path, so a
worker process reaches planners registered in another process or by plugin
the same way.

Run context is not identity: the device a run asks for reaches planners that
take one when they are built, and never enters the label or the parameters.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .base import Planner
from .registry import UnknownParameterError, _load, make, planner_class


class PlannerConfigError(ValueError):
    """A planner name with parameters that cannot build a planner; the message names the parameter."""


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

    def build(self, device: str | None = None) -> Planner:
        """The planner, constructed from the class at ``target``; ``device`` goes to planners that take one and set none."""
        cls = _load(self.name, self.target)
        params = dict(self.params)
        if device is not None and "device" in cls.param_names() and "device" not in params:
            params["device"] = device
        return cls(**params)


def spec(name: str, **params: Any) -> PlannerSpec:
    """The configuration of planner ``name`` with these hyperparameters, checked by building it once.

    Unknown names raise :class:`~planners.UnknownPlannerError` (with close
    matches); unknown parameters and values the planner's constructor refuses
    raise :class:`PlannerConfigError`.  Constructors do no work, so this is cheap.
    """
    cls = planner_class(name)
    try:
        make(name, **params)
    except UnknownParameterError as error:
        raise PlannerConfigError(str(error)) from None
    except (TypeError, ValueError) as error:
        raise PlannerConfigError(f"planner {name!r}: {error}") from None
    plain = {key: value.item() if isinstance(value, np.generic) else value for key, value in params.items()}  # JSON-ready labels
    return PlannerSpec(name, plain, f"{cls.__module__}:{cls.__qualname__}", frozenset(cls.tags), cls.description)


def _show(value: object) -> str:
    return json.dumps(value) if not isinstance(value, str) else value

"""The Planner contract, the registry, the conformance suite and the classical planners.

    import planners, terrain
    astar = planners.make("astar")
    plan = astar.plan(terrain.make("grid-random-v1", size=64, seed=0), goal=(5, 5), starts=[(60, 60), (30, 2)])
"""

from .base import KNOWN_TAGS, BudgetExhausted, Planner
from .checks import PlannerCheckError, check_planner, planner_checks
from .plan import STATUSES, Budget, Plan, RoverBatch, RoverPlan, Status
from .registry import (
    ENTRY_POINT_GROUP,
    PlannerInfo,
    PlannerLoadError,
    UnknownParameterError,
    UnknownPlannerError,
    available,
    make,
    planner_class,
    register,
    unregister,
)
from .spec import PlannerConfigError, PlannerSpec, spec

__all__ = [
    "ENTRY_POINT_GROUP",
    "KNOWN_TAGS",
    "Budget",
    "BudgetExhausted",
    "Plan",
    "Planner",
    "PlannerCheckError",
    "PlannerConfigError",
    "PlannerInfo",
    "PlannerLoadError",
    "PlannerSpec",
    "RoverBatch",
    "RoverPlan",
    "STATUSES",
    "Status",
    "UnknownParameterError",
    "UnknownPlannerError",
    "available",
    "check_planner",
    "make",
    "planner_checks",
    "planner_class",
    "register",
    "spec",
    "unregister",
]

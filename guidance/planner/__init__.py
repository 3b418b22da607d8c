"""The cover-seeking motion-primitive planner of thesis chapter 6 (MPL with a tactical cost).

    plan(omap, start, goal, PlannerConfig())  -> PlanResult (trajectory, cost terms, status)
    LPAStar(graph)                            incremental replanning when the map changes
    refine(...)                               tunnel refinement (6.3)-(6.6)
    reference(...), ReplanPolicy              following the plan with the MPC (section 6.4)

Modules: primitives (6.7) -> cost (6.8)-(6.12) -> heuristic -> kernels (numba) -> lattice
(the graph) -> astar / lpastar -> trajectory -> refine, follow; plan ties them together.
"""

from guidance.planner.cost import CoverCost, CoverMode, cover_cost
from guidance.planner.follow import Reference, ReplanDecision, ReplanPolicy, ReplanReason, reference
from guidance.planner.heuristic import GoalRegion, HeuristicKind
from guidance.planner.lpastar import LPAStar
from guidance.planner.plan import PlannerConfig, make_graph, plan
from guidance.planner.primitives import ControlSpace, Limits, make_primitives
from guidance.planner.refine import RefineResult, refine
from guidance.planner.result import PlanResult, PlanStatus
from guidance.planner.trajectory import CostTerms, Segment, Trajectory, cover_time

__all__ = [
    "ControlSpace",
    "CostTerms",
    "CoverCost",
    "CoverMode",
    "GoalRegion",
    "HeuristicKind",
    "LPAStar",
    "Limits",
    "PlanResult",
    "PlanStatus",
    "PlannerConfig",
    "Reference",
    "RefineResult",
    "ReplanDecision",
    "ReplanPolicy",
    "ReplanReason",
    "Segment",
    "Trajectory",
    "cover_cost",
    "cover_time",
    "make_graph",
    "make_primitives",
    "plan",
    "reference",
    "refine",
]

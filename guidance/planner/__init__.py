"""The cover-seeking motion-primitive planner of thesis chapter 6 (MPL with a tactical cost).

    plan(omap, start, goal, PlannerConfig())  -> PlanResult (trajectory, cost terms, status)
    LPAStar(graph)                            incremental replanning when the map changes
    refine(...)                               tunnel refinement (6.3)-(6.6)
    reference(...), ReplanPolicy              following the plan with the MPC (section 6.4)

Modules: primitives (6.7) -> cost (6.8)-(6.12) -> heuristic -> kernels (numba) -> lattice
(the graph) -> astar / lpastar -> trajectory -> refine, follow; plan ties them together.
"""

from guidance import keep_functions, lazy_attributes

# name -> defining module, imported on first use (guidance.lazy_attributes)
_LAZY = {
    "CoverCost": "guidance.planner.cost",
    "CoverMode": "guidance.planner.cost",
    "cover_cost": "guidance.planner.cost",
    "Reference": "guidance.planner.follow",
    "ReplanDecision": "guidance.planner.follow",
    "ReplanPolicy": "guidance.planner.follow",
    "ReplanReason": "guidance.planner.follow",
    "reference": "guidance.planner.follow",
    "GoalRegion": "guidance.planner.heuristic",
    "HeuristicKind": "guidance.planner.heuristic",
    "LPAStar": "guidance.planner.lpastar",
    "PlannerConfig": "guidance.planner.plan",
    "make_graph": "guidance.planner.plan",
    "plan": "guidance.planner.plan",
    "ControlSpace": "guidance.planner.primitives",
    "Limits": "guidance.planner.primitives",
    "make_primitives": "guidance.planner.primitives",
    "RefineResult": "guidance.planner.refine",
    "refine": "guidance.planner.refine",
    "PlanResult": "guidance.planner.result",
    "PlanStatus": "guidance.planner.result",
    "CostTerms": "guidance.planner.trajectory",
    "Segment": "guidance.planner.trajectory",
    "Trajectory": "guidance.planner.trajectory",
    "cover_time": "guidance.planner.trajectory",
}


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY)


keep_functions(__name__, ("plan", "refine"))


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

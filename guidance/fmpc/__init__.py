"""Fast MPC (Wang & Boyd; thesis chapter 2): the problem, its exact QP, and the barrier solver.

``from guidance.fmpc import MpcProblem, FastMPC, MpcSolution, SolveStatus``
"""

from guidance.fmpc.problem import MpcProblem
from guidance.fmpc.solution import MpcSolution, SolveStatus
from guidance.fmpc.solver import FastMPC

__all__ = ["FastMPC", "MpcProblem", "MpcSolution", "SolveStatus"]

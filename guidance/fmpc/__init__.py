"""Fast MPC (Wang & Boyd; thesis chapter 2): the problem, its exact QP, and the barrier solver.

``from guidance.fmpc import MpcProblem, FastMPC, FastMpcSettings, MpcSolution, SolveStatus``
"""

from guidance.fmpc.problem import MpcProblem
from guidance.fmpc.solution import MpcSolution, SolveStatus
from guidance.fmpc.solver import FastMPC, FastMpcSettings

__all__ = ["FastMPC", "FastMpcSettings", "MpcProblem", "MpcSolution", "SolveStatus"]

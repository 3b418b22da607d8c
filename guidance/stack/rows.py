"""The MPC problem the stack solves, but for its cost: dynamics, the limit rows at the speed
cap in force, and the kept region's corridor rows (hard and soft (5.45)-(5.47)).

    rows = MpcRows(model, settings, Q, R, Qf)
    rows.problem(region)     the base problem with the region's rows; rebuilt only when the
                             region or the cap changes, so the solver reloads only that
    rows.set_speed(v)        the limit rows at a speed cap of v m/s per velocity component
    rows.speed_limit         the cap in force
"""

from __future__ import annotations

import numpy as np

from guidance.corridor import RegionResult, stage_constraints
from guidance.fmpc import MpcProblem
from guidance.fmpc.limits import limit_rows
from guidance.model import N_STATE


class MpcRows:
    def __init__(self, model, settings, Q, R, Qf) -> None:
        s = self.settings = settings
        self.params = model.params
        self.speed_limit = s.max_speed
        Fx, Fu, f, Ff, ff = self._limits = self._limit_rows(s.max_speed)
        T = s.T
        self.base = MpcProblem(
            model.Ad, model.Bd, Q, R, Qf, T, Fx, Fu, f, Ff, ff, w=model.w_bar,
            x_ref=np.zeros((T, N_STATE)), u_ref=np.tile(model.hover_input, (T, 1)),
            soft_weight=s.soft_weight, soft_rho=s.soft_rho)
        self._problem, self._region = self.base, None

    def _limit_rows(self, max_speed: float):
        s = self.settings
        Fx, Fu, f, state_rows = limit_rows(self.params, s.max_tilt, max_speed, s.max_torque)
        return Fx, Fu, f, Fx[state_rows], f[state_rows]

    def set_speed(self, v: float) -> None:
        if v == self.speed_limit:
            return
        self._limits = self._limit_rows(v)
        _, _, f, _, ff = self._limits
        self.base = self.base.replace(f=f, ff=ff)
        self._problem, self._region = self.base, None  # the region's rows are laid again
        self.speed_limit = v

    def problem(self, region: RegionResult | None) -> MpcProblem:
        if region is self._region:
            return self._problem
        Fx, Fu, f, Ff, ff = self._limits
        c = stage_constraints(region)
        self._problem = self.base.replace(
            Fx=np.vstack([c.Fx, Fx]), Fu=np.vstack([c.Fu, Fu]), f=np.concatenate([c.f, f]),
            Ff=np.vstack([c.Ff, Ff]), ff=np.concatenate([c.ff, ff]),
            Fx_soft=c.Fx_soft, Fu_soft=c.Fu_soft, f_soft=c.f_soft,
            Ff_soft=c.Ff_soft, ff_soft=c.ff_soft)
        self._region = region
        return self._problem

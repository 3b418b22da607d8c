"""The simulated vehicle's parameters: the shared vehicle description of ``common.vehicle``.

The nonlinear model (3.1)-(3.13) needs every quantity of a vehicle file (``common/vehicles/``),
so the simulator's parameters are the ``Vehicle`` itself; ``QuadParams`` is its name in the
SITL (physics, controller, mixer), ``load_vehicle`` loads one by name or path.
"""

from __future__ import annotations

from common.vehicle import Vehicle, load_vehicle

QuadParams = Vehicle

__all__ = ["QuadParams", "load_vehicle"]

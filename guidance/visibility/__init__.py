"""Cover from observers: line of sight on the voxel grid, a detection rate and exposure.

    from guidance.visibility import Visibility, DetectionModel, trajectory_exposure
    vis = Visibility.of(omap, world.observers)      # one sweep + ball per observer (memoised)
    report = trajectory_exposure(vis, DetectionModel(), t, p, reference=(t_sp, p_sp))

Modules: detection.py (the rate model), sweep.py (the compiled propagation sweep), exact.py
(Amanatides-Woo, the oracle), ball.py (the vehicle's whole body), field.py (fields on a map),
exposure.py (metrics of a trajectory), smooth.py (the blurred rate an optimiser follows).
Observers are ``common.world.Observer`` (world files list them; their validation is there).
"""

from common.world import Observer
from guidance.visibility.detection import SEEN, DetectionModel, RangeLaw, seen_by
from guidance.visibility.exposure import Exposure, exposure, trajectory_exposure
from guidance.visibility.field import (
    Visibility,
    disagreement,
    exact_field,
    rate_field,
    raw_field,
    visibility_field,
)
from guidance.visibility.smooth import SmoothRate, smooth_rate

__all__ = [
    "SEEN",
    "DetectionModel",
    "Exposure",
    "Observer",
    "RangeLaw",
    "Visibility",
    "disagreement",
    "exact_field",
    "exposure",
    "rate_field",
    "raw_field",
    "SmoothRate",
    "seen_by",
    "smooth_rate",
    "trajectory_exposure",
    "visibility_field",
]

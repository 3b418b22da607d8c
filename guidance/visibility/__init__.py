"""Cover from observers: line of sight on the voxel grid, a detection rate and exposure.

    from guidance.visibility import Visibility, DetectionModel, trajectory_exposure
    vis = Visibility.of(omap, world.observers)      # one sweep + ball per observer (memoised)
    report = trajectory_exposure(vis, DetectionModel(), t, p, reference=(t_sp, p_sp))

Modules: detection.py (the rate model), sweep.py (the compiled propagation sweep), exact.py
(Amanatides-Woo, the oracle), ball.py (the vehicle's whole body), field.py (fields on a map),
exposure.py (metrics of a trajectory), smooth.py (the blurred rate an optimiser follows).
Observers are ``common.world.Observer`` (world files list them; their validation is there).
"""

from guidance import keep_functions, lazy_attributes

# name -> defining module, imported on first use (guidance.lazy_attributes: the planner needs
# DetectionModel and rate_field, not the exposure metrics or the smoothed field)
_LAZY = {
    "Observer": "common.world",
    "SEEN": "guidance.visibility.detection",
    "DetectionModel": "guidance.visibility.detection",
    "RangeLaw": "guidance.visibility.detection",
    "seen_by": "guidance.visibility.detection",
    "Exposure": "guidance.visibility.exposure",
    "exposure": "guidance.visibility.exposure",
    "trajectory_exposure": "guidance.visibility.exposure",
    "Visibility": "guidance.visibility.field",
    "disagreement": "guidance.visibility.field",
    "exact_field": "guidance.visibility.field",
    "rate_field": "guidance.visibility.field",
    "raw_field": "guidance.visibility.field",
    "visibility_field": "guidance.visibility.field",
    "SmoothRate": "guidance.visibility.smooth",
    "smooth_rate": "guidance.visibility.smooth",
}


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY)
keep_functions(__name__, ("exposure",))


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

"""The frames a map cloud may arrive in, each brought into NED by one configured transform.

    p_ned = R p_frame + t        R (3, 3) a proper rotation, t (3,) m: the frame's origin in NED

``tacguide_ned`` is the world's NED frame (identity; what ``tacguide publish-map`` writes) and
cannot be redefined. A transform is stated once, in the configuration, as

    "enu" | "flu" | "ned"                          axes only (t = 0)
    {"rotation": "enu" | [w, x, y, z] | [[3 x 3]], "translation": [x, y, z]}

with [w, x, y, z] the rotation frame -> NED (common/rotations.py). ``enu``: x east, y north,
z up (ROS's map convention); ``flu``: x forward (north), y left, z up (REP 103 body axes at a
north-facing start). Both matrices are their own inverse, so the name says the axes, not a
direction. A cloud whose frame_id is not configured is refused by ``Frames.to_ned``, never
guessed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.rotations import quat_to_matrix
from common.world import MOCAP_AXES
from guidance.errors import InvalidInputError

NED_FRAME = "tacguide_ned"
AXES = {"ned": MOCAP_AXES["NED"], "enu": MOCAP_AXES["ENU"], "flu": np.diag([1.0, -1.0, -1.0])}


class UnknownFrameError(InvalidInputError):
    """A cloud in a frame with no configured transform."""


@dataclass(frozen=True)
class FrameTransform:
    """p_ned = rotation @ p + translation."""

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=np.float64)
        t = np.asarray(self.translation, dtype=np.float64)
        if r.shape != (3, 3) or not np.all(np.isfinite(r)):
            raise InvalidInputError(f"rotation: expected a finite 3 x 3 matrix, got {r.tolist()}")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise InvalidInputError("rotation: not a proper rotation (R'R = I, det R = +1)")
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise InvalidInputError(f"translation: expected 3 finite numbers (m), got {t!r}")
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", t)

    @staticmethod
    def identity() -> FrameTransform:
        return FrameTransform(np.eye(3), np.zeros(3))

    @staticmethod
    def parse(spec, where: str = "transform") -> FrameTransform:
        """A transform from its configuration form (see the module docstring)."""
        if isinstance(spec, str):
            spec = {"rotation": spec}
        if not isinstance(spec, dict) or set(spec) - {"rotation", "translation"}:
            raise InvalidInputError(
                f"{where}: expected \"enu\"/\"flu\"/\"ned\" or {{\"rotation\": ..., "
                f"\"translation\": [x, y, z]}}, got {spec!r}"
            )
        rot = spec.get("rotation", "ned")
        try:
            if isinstance(rot, str):
                if rot not in AXES:
                    raise InvalidInputError(f"axes {rot!r}: expected one of {sorted(AXES)}")
                r = AXES[rot]
            elif np.shape(rot) == (4,):
                q = np.asarray(rot, dtype=np.float64)
                if not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
                    raise InvalidInputError(f"quaternion {q.tolist()} is not a rotation")
                r = quat_to_matrix(q)
            else:
                r = np.asarray(rot, dtype=np.float64)
            return FrameTransform(r, spec.get("translation", [0.0, 0.0, 0.0]))
        except (InvalidInputError, TypeError, ValueError) as exc:
            raise InvalidInputError(f"{where}: {exc}") from None

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Points (N, 3) in the frame -> NED."""
        return points @ self.rotation.T + self.translation


class Frames:
    """frame_id -> FrameTransform; ``tacguide_ned`` is always there (identity)."""

    def __init__(self, transforms: dict[str, FrameTransform] | None = None) -> None:
        transforms = dict(transforms or {})
        if NED_FRAME in transforms:
            raise InvalidInputError(f"frames: {NED_FRAME!r} is the world's NED frame; it has no "
                                    "transform to configure")
        for name, tf in transforms.items():
            if not name or not isinstance(tf, FrameTransform):
                raise InvalidInputError(f"frames: {name!r} needs a name and a FrameTransform")
        self._tf = {NED_FRAME: FrameTransform.identity(), **transforms}

    @staticmethod
    def parse(table: dict) -> Frames:
        """From a configuration table {frame_id: transform spec}."""
        return Frames({k: FrameTransform.parse(v, f"frames.{k}") for k, v in table.items()})

    @property
    def names(self) -> list[str]:
        return sorted(self._tf)

    def to_ned(self, frame_id: str, points: np.ndarray) -> np.ndarray:
        tf = self._tf.get(frame_id)
        if tf is None:
            raise UnknownFrameError(
                f"frame_id {frame_id!r} has no configured transform (configured: {self.names})"
            )
        return points if frame_id == NED_FRAME else tf.apply(points)

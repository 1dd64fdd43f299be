"""Cameras for the offscreen renderer: a pinhole :class:`Camera` and helpers that place one.

Conventions: right-handed world, **+z up**, meters. Camera axes are x right, y down, z forward
(depth, meters); pixel (row i, column j) has its centre at image coordinates (j + 0.5, i + 0.5).
Azimuth and elevation (degrees) place a camera at
``target + distance * (cos(el) cos(az), cos(el) sin(az), sin(el))``: azimuth 0 looks from +x
toward -x, azimuth 90 from +y toward -y, so a body facing -y (the project's rest frame) is seen
from the front at azimuth -90 and from its right side (-x) at azimuth 180.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Camera", "look_at_camera", "frame_points"]


def _array(name: str, x: Any, dtype: type | None) -> np.ndarray:
    if hasattr(x, "detach"):  # a torch tensor
        x = x.detach().cpu().numpy()
    try:
        return np.asarray(x, dtype=dtype)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be numeric array-like, got {type(x).__name__}.") from err


def _vec3(name: str, x: Any) -> tuple[float, float, float]:
    a = _array(name, x, np.float64)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ValueError(f"{name} must be 3 finite numbers (x, y, z), got {np.shape(a)} {a}.")
    return float(a[0]), float(a[1]), float(a[2])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with square pixels.

    Attributes:
        position: (3,) camera centre in the world, meters.
        target: (3,) world point at the image centre, meters.
        up: (3,) world direction shown upward in the image (default +z); not parallel to the view.
        fov_deg: vertical field of view in degrees, in (0, 180).
        width, height: image size in pixels.
        near: near clipping distance along the view axis, meters; nearer geometry is cut away.
    """

    position: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 40.0
    width: int = 640
    height: int = 480
    near: float = 0.01

    def __post_init__(self) -> None:
        for name in ("position", "target", "up"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))
        if not 0.0 < float(self.fov_deg) < 180.0:
            raise ValueError(f"fov_deg must be in (0, 180) degrees, got {self.fov_deg}.")
        if int(self.width) < 1 or int(self.height) < 1:
            raise ValueError(f"width and height must be >= 1 pixel, got {self.width}x"
                             f"{self.height}.")
        if not float(self.near) > 0.0:
            raise ValueError(f"near must be > 0 meters, got {self.near}.")
        forward = np.subtract(self.target, self.position)
        if np.linalg.norm(forward) < 1e-9:
            raise ValueError("position and target coincide; put the camera away from the target.")
        if np.linalg.norm(np.cross(_unit(forward), _unit(np.asarray(self.up)))) < 1e-6:
            raise ValueError("up is parallel to the view direction; pass another up, "
                             "e.g. (0, 1, 0).")

    @property
    def focal(self) -> float:
        """Focal length in pixels (same for x and y)."""
        return 0.5 * self.height / math.tan(math.radians(self.fov_deg) / 2.0)

    def rotation(self) -> np.ndarray:
        """(3, 3) world-to-camera rotation; rows are the right, down and forward world axes."""
        forward = _unit(np.subtract(self.target, self.position))
        right = _unit(np.cross(forward, self.up))
        return np.stack([right, np.cross(forward, right), forward])

    def to_camera(self, points: Any) -> np.ndarray:
        """(..., 3) world points (m) -> (..., 3) camera coordinates (x right, y down, z depth)."""
        return (_array("points", points, np.float64) - self.position) @ self.rotation().T

    def project(self, points: Any) -> tuple[np.ndarray, np.ndarray]:
        """(..., 3) world points -> ((..., 2) pixel coordinates (x, y), (...,) depth in m).

        Pixel coordinates follow the module convention (pixel (i, j) centre at (j + .5, i + .5));
        points behind the camera get a negative depth and meaningless coordinates.
        """
        c = self.to_camera(points)
        z = c[..., 2]
        safe = np.where(np.abs(z) < 1e-12, 1e-12, z)
        xy = self.focal * c[..., :2] / safe[..., None]
        return xy + np.array([self.width / 2.0, self.height / 2.0]), z


def _direction(azimuth_deg: float, elevation_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vector from the target to the camera, and an up vector valid looking straight down."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    if abs(math.cos(el)) > 1e-6:
        return d, np.array([0.0, 0.0, 1.0])
    return d, -math.copysign(1.0, d[2]) * np.array([math.cos(az), math.sin(az), 0.0])


def look_at_camera(target: Any, distance: float, azimuth_deg: float, elevation_deg: float, *,
                   fov_deg: float = 40.0, width: int = 640, height: int = 480,
                   near: float = 0.01) -> Camera:
    """A camera ``distance`` meters from ``target`` (3,) in the direction given by azimuth and
    elevation in degrees (module convention: azimuth 0 on +x looking toward -x, 90 on +y;
    elevation positive above the target)."""
    if not distance > 0:
        raise ValueError(f"distance must be > 0 meters, got {distance}.")
    d, up = _direction(azimuth_deg, elevation_deg)
    t = np.asarray(_vec3("target", target))
    return Camera(tuple(t + distance * d), tuple(t), tuple(up), fov_deg, width, height, near)


def frame_points(points: Any, azimuth_deg: float = -90.0, elevation_deg: float = 15.0, *,
                 fov_deg: float = 40.0, width: int = 640, height: int = 480,
                 margin: float = 0.1, near: float = 0.01) -> Camera:
    """The nearest camera, looking from the given direction (degrees, module convention), that
    shows every point of ``points`` (..., 3) in meters, e.g. a whole motion's vertices or a hand.

    ``margin`` in [0, 1) is the fraction of the image half-width and half-height left free on
    each side. The target is re-centred on the points' projected extent, not their bounding box.
    """
    pts = _array("points", points, np.float64)
    if pts.size == 0 or pts.shape[-1] != 3 or not np.isfinite(pts).all():
        raise ValueError(f"points must be a non-empty (..., 3) array of finite coordinates, got "
                         f"shape {pts.shape}.")
    pts = pts.reshape(-1, 3)
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"margin must be in [0, 1), got {margin}.")
    d, up = _direction(azimuth_deg, elevation_deg)
    rot = Camera(tuple(d), (0.0, 0.0, 0.0), tuple(up)).rotation()
    tan_v = math.tan(math.radians(fov_deg) / 2.0) * (1.0 - margin)
    tan_h = tan_v * width / height

    def fit(target: np.ndarray) -> tuple[float, np.ndarray]:
        """Smallest distance showing every point from ``target``, and the points there."""
        x, y, z = ((pts - target) @ rot.T).T
        dist = max(float(np.max(np.abs(x) / tan_h - z)), float(np.max(np.abs(y) / tan_v - z)),
                   float(np.max(2.0 * near - z)), 1e-3)
        return dist, np.stack([x / (z + dist), y / (z + dist)])

    target = 0.5 * (pts.min(0) + pts.max(0))
    for _ in range(4):  # re-centre on the projected extent; the final fit() sees every point
        dist, uv = fit(target)
        target = target + 0.5 * (uv.max(1) + uv.min(1)) * dist @ rot[:2]
    dist, _ = fit(target)
    return Camera(tuple(target - dist * rot[2]), tuple(target), tuple(up), fov_deg, width, height,
                  near)

"""The z-up bounding box of a point cluster, as the cluster planner
(:mod:`bt_manip.services.grasp_planning`) fits it: outliers trimmed along each axis, yaw by PCA of
the horizontal coordinates (refined by a minimum-area search, which settles the yaw of nearly
square footprints), bounds from the 0.5 / 99.5 percentiles along each axis and z (sensor noise does
not inflate the box).

Frames: points in the robot's ``robot_frame`` (z up); lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray


@dataclass(frozen=True)
class ClusterBox:
    """A z-up bounding box of a point cluster (robot_frame).

    Attributes:
        center: (3,) box centre (x, y at the footprint's centre, z half-way up).
        yaw: Angle (rad) of ``axes[0]`` about z, in (-pi/2, pi/2].
        axes: (2, 3) the horizontal box axes as unit vectors; ``axes[0]`` is the major one.
        extents: (2,) full extents along ``axes`` (m).
        z_min: Lowest point (m): the table top is taken to be here.
        z_max: Highest point (m).
        num_points: Points left after trimming.
        num_trimmed: Points dropped as outliers.
        area_ratio: Largest over smallest footprint area of the yaw-rotated bounding rectangles:
            about 1 for a round footprint, at least 2 for a rectangle.
    """

    center: FloatArray
    yaw: float
    axes: FloatArray
    extents: FloatArray
    z_min: float
    z_max: float
    num_points: int
    num_trimmed: int
    area_ratio: float = 2.0

    @property
    def height(self) -> float:
        """Box height (m)."""
        return self.z_max - self.z_min

    @property
    def is_round(self) -> bool:
        """Whether the footprint looks round (no preferred closing direction)."""
        return self.area_ratio < 1.3


def _percentiles(v: FloatArray, pcts: tuple[float, float]) -> FloatArray:
    """Nearest-rank percentiles of ``v`` (N,) or (N, K) along axis 0: (2,) or (2, K). Cheaper than np.percentile."""
    srt = np.sort(v, axis=0)
    n = len(srt)
    idx = [min(n - 1, max(0, int(round(p / 100.0 * (n - 1))))) for p in pcts]
    return srt[idx]


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of two 3-vectors (np.cross is slow for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _trim_mask(v: FloatArray, lo_pct: float, hi_pct: float, rel: float, abs_margin: float) -> np.ndarray:
    """Inliers of a 1-D sample: within the percentile range widened by ``rel`` x range + ``abs_margin``.

    The percentiles come from a stride subsample of at most ~2,000 values (plenty for 2/98 %).
    """
    lo, hi = _percentiles(v[:: max(1, len(v) // 2000)], (lo_pct, hi_pct))
    pad = rel * (hi - lo) + abs_margin
    return (v >= lo - pad) & (v <= hi + pad)


def fit_bounding_box(points: FloatArray, trim_percentile: float = 2.0, trim_margin: float = 0.005,
                     max_fit_points: int = 600, bound_percentile: float = 0.5) -> ClusterBox:
    """The z-up bounding box of a cluster, with outliers trimmed.

    Trimming: along x, y and z (then again along the box axes) a point is an outlier when it lies
    beyond the [p, 100 - p] percentile range widened by 5 % of that range plus ``trim_margin``:
    far stray points go, the true edges (within a few percent of the percentiles) stay.

    Yaw: PCA of the trimmed horizontal coordinates, then compared against a minimum-area search
    over yaws (3 degree grid, refined to 0.25 degree) on at most ``max_fit_points`` points; the
    minimum-area yaw wins when its footprint is more than 2 % smaller (nearly square footprints,
    where PCA is undetermined).

    Bounds: the [b, 100 - b] percentiles of the inliers along each box axis and z, so that sensor
    noise does not inflate the box by its extreme values.

    Args:
        points: (N, 3) points in robot_frame (z up), N >= 3.
        trim_percentile: p above (percent).
        trim_margin: Absolute widening of the inlier range (m).
        max_fit_points: Subsample size for the yaw search (deterministic stride).
        bound_percentile: b above (percent).

    Raises:
        ServiceError: fewer than 3 points, or not of shape (N, 3).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
        raise ServiceError(f"fit_bounding_box needs points of shape (N >= 3, 3), got {p.shape}")
    lo_pct, hi_pct = trim_percentile, 100.0 - trim_percentile
    keep = np.ones(len(p), dtype=bool)
    for k in range(3):
        keep &= _trim_mask(p[:, k], lo_pct, hi_pct, 0.05, trim_margin)
    q = p[keep]
    xy = q[:, :2]
    mean = xy.mean(axis=0)
    cov = np.cov((xy - mean).T) if len(xy) > 1 else np.eye(2)
    w, v = np.linalg.eigh(cov)
    major = v[:, int(np.argmax(w))]
    yaw = math.atan2(major[1], major[0])

    # minimum-area refinement on a subsample
    sub = xy[:: max(1, len(xy) // max_fit_points)] - mean

    def areas(angles: FloatArray) -> FloatArray:
        c, s = np.cos(angles), np.sin(angles)
        u = sub @ np.stack([c, s])     # (n, A) coordinate along the axis at angle
        t = sub @ np.stack([-s, c])
        return (u.max(0) - u.min(0)) * (t.max(0) - t.min(0))

    grid = np.deg2rad(np.arange(0.0, 90.0, 3.0))
    ga = areas(grid)
    area_ratio = float(ga.max() / max(float(ga.min()), 1e-12))
    best = float(grid[int(np.argmin(ga))])
    fine = best + np.deg2rad(np.arange(-3.0, 3.01, 0.25))
    fa = areas(fine)
    best = float(fine[int(np.argmin(fa))])
    if float(fa.min()) < 0.98 * float(areas(np.array([yaw]))[0]):
        yaw = best

    def axes_of(a: float) -> FloatArray:
        return np.array([[math.cos(a), math.sin(a), 0.0], [-math.sin(a), math.cos(a), 0.0]])

    ax = axes_of(yaw)
    uv = q[:, :2] @ ax[:, :2].T
    keep2 = (_trim_mask(uv[:, 0], lo_pct, hi_pct, 0.05, trim_margin)
             & _trim_mask(uv[:, 1], lo_pct, hi_pct, 0.05, trim_margin))
    q, uv = q[keep2], uv[keep2]
    bp = (bound_percentile, 100.0 - bound_percentile)
    lo, hi = _percentiles(uv, bp)
    ext = hi - lo
    if ext[1] > ext[0]:  # axes[0] is the major axis
        yaw += math.pi / 2
        ax = axes_of(yaw)
        uv = q[:, :2] @ ax[:, :2].T
        lo, hi = _percentiles(uv, bp)
        ext = hi - lo
    # canonical yaw in (-pi/2, pi/2]
    while yaw <= -math.pi / 2:
        yaw += math.pi
    while yaw > math.pi / 2:
        yaw -= math.pi
    new_ax = axes_of(yaw)
    if float(new_ax[0] @ ax[0]) < 0:  # flipped by pi: the box is the same, re-express it
        lo, hi = -hi, -lo
    ax = new_ax
    mid = (lo + hi) / 2
    z_min, z_max = (float(v) for v in _percentiles(q[:, 2], bp))
    center = mid[0] * ax[0] + mid[1] * ax[1]
    center[2] = (z_min + z_max) / 2
    return ClusterBox(center=center, yaw=yaw, axes=ax, extents=ext, z_min=z_min, z_max=z_max,
                      num_points=len(q), num_trimmed=len(p) - len(q), area_ratio=area_ratio)


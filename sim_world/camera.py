"""A simulated depth camera: pybullet's TINY renderer (headless) with a segmentation mask.

Images are (H, W) or (H, W, 3) arrays, row 0 at the top. Depth is deprojected to world points
(m) with the inverse of the renderer's projection x view matrix. Noise is Gaussian on the
linear depth (along the optical axis), drawn from the injected generator.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bt_manip.geometry import FloatArray
from sim_world.scene import CameraSpec
from sim_world.world import SimWorld


@dataclass(frozen=True, eq=False)
class Frame:
    """One rendered frame.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) linear depth along the optical axis (m); ``far`` where nothing is hit.
        segmentation: (H, W) int body id per pixel, -1 for background.
        points: (H, W, 3) world points of each pixel (m), from the (noisy) depth.
    """

    rgb: np.ndarray
    depth: FloatArray
    segmentation: np.ndarray
    points: FloatArray


class SimCamera:
    """A pinhole depth camera in a :class:`~sim_world.world.SimWorld`.

    Args:
        world: The world to render.
        spec: Intrinsics (width, height, vertical fov in degrees), pose (eye, target, up), clipping
            and depth noise; default the scene's camera.
    """

    def __init__(self, world: SimWorld, spec: CameraSpec | None = None) -> None:
        self.world = world
        self.spec = spec or world.scene.camera

    def with_size(self, width: int, height: int) -> SimCamera:
        """The same camera with another image size."""
        return SimCamera(self.world, replace(self.spec, width=width, height=height))

    def matrices(self) -> tuple[list[float], list[float]]:
        """pybullet's (view, projection) matrices, column-major flat lists of 16."""
        c, s = self.world.client, self.spec
        view = c.computeViewMatrix(list(s.eye), list(s.target), list(s.up))
        proj = c.computeProjectionMatrixFOV(s.fov, s.width / s.height, s.near, s.far)
        return view, proj

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) as (column, row) of world points (N, 3) in :meth:`render_rgb`'s image."""
        s = self.spec
        view, proj = self.matrices()
        m = np.asarray(proj, dtype=float).reshape(4, 4, order="F") @ np.asarray(view, dtype=float).reshape(4, 4, order="F")
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        clip = np.c_[pts, np.ones(len(pts))] @ m.T
        ndc = clip[:, :2] / clip[:, 3:4]
        # the inverse of _deproject's pixel <-> NDC mapping
        return np.c_[(ndc[:, 0] + 1.0) * s.width / 2.0, (1.0 - ndc[:, 1]) * s.height / 2.0 - 1.0]

    def capture(self, rng: np.random.Generator | None = None, with_rgb: bool = True) -> Frame:
        """Render a frame; ``rng`` draws depth noise when the spec's ``depth_noise`` > 0."""
        c, s = self.world.client, self.spec
        view, proj = self.matrices()
        _, _, rgba, zbuf, seg = c.getCameraImage(s.width, s.height, view, proj, renderer=c.ER_TINY_RENDERER)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(s.height, s.width, 4)[:, :, :3].copy() if with_rgb \
            else np.zeros((s.height, s.width, 3), np.uint8)
        zbuf = np.asarray(zbuf, dtype=float).reshape(s.height, s.width)
        seg = np.asarray(seg, dtype=np.int64).reshape(s.height, s.width)
        n, f = s.near, s.far
        depth = f * n / (f - (f - n) * zbuf)
        if s.depth_noise > 0:
            if rng is None:
                raise ValueError("depth noise needs a generator (rng)")
            hit = seg >= 0
            depth = depth + np.where(hit, rng.normal(0.0, s.depth_noise, depth.shape), 0.0)
            zbuf = (f - f * n / depth) / (f - n)
        points = self._deproject(zbuf, view, proj)
        return Frame(rgb, depth, seg, points)

    def render_rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 colour image."""
        c, s = self.world.client, self.spec
        view, proj = self.matrices()
        _, _, rgba, _, _ = c.getCameraImage(s.width, s.height, view, proj, renderer=c.ER_TINY_RENDERER,
                                            flags=c.ER_NO_SEGMENTATION_MASK)
        return np.asarray(rgba, dtype=np.uint8).reshape(s.height, s.width, 4)[:, :, :3].copy()

    def _deproject(self, zbuf: FloatArray, view: list[float], proj: list[float]) -> FloatArray:
        s = self.spec
        v = np.asarray(view, dtype=float).reshape(4, 4, order="F")
        p = np.asarray(proj, dtype=float).reshape(4, 4, order="F")
        inv = np.linalg.inv(p @ v)
        # The TINY renderer samples pixel (row j, column i) at NDC x = 2i/W - 1, y = 1 - 2(j+1)/H (its
        # raster runs bottom-up from integer positions); measured: exact to 1e-5 m on a box's faces.
        u = 2.0 * np.arange(s.width) / s.width - 1.0
        w = 1.0 - 2.0 * (np.arange(s.height) + 1.0) / s.height
        x, y = np.meshgrid(u, w)
        ndc = np.stack([x, y, 2.0 * zbuf - 1.0, np.ones_like(x)], -1).reshape(-1, 4)
        world = ndc @ inv.T
        pts = world[:, :3] / world[:, 3:4]
        return pts.reshape(s.height, s.width, 3)

    def cluster(self, frame: Frame, body: int) -> FloatArray:
        """World points (N, 3) of the pixels showing ``body``."""
        return frame.points[frame.segmentation == body]

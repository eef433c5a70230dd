"""Time parameterisation of joint paths by TOPP-RA, sampled at the robot's control rate.

A path (M, dof) of joint waypoints (rad, ``RobotModel.arm_joints`` order) becomes a cubic spline
through the waypoints, parameterised by the cumulative joint-space (L2) distance ``s`` (rad),
timed by TOPP-RA under the joint velocity (rad/s) and acceleration (rad/s^2) limits of the robot
model, scaled by factors in (0, 1], and sampled every ``robot.control_period`` seconds.

Checks on every output:

* Path: the spline may not leave the waypoints' polyline (the straight segments a motion planner
  collision-checked) by more than ``max_deviation`` (rad, per joint, compared at equal ``s``);
  segments where it does get extra waypoints on the segment until it does not.
* Limits: the sampled velocities and accelerations are measured; if any exceeds its limit by more
  than ``tolerance`` (TOPP-RA enforces the acceleration constraint at its gridpoints only), the
  trajectory is slowed uniformly in time (velocity / f, acceleration / f^2) so that it does not.
"""

from __future__ import annotations

import functools
import importlib.util
import logging
import math
import numbers
import sys
from types import ModuleType
from typing import Any

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.geometry import FloatArray
from bt_manip.robot import RobotModel
from bt_manip.services.base import Trajectory

log = logging.getLogger(__name__)


class _DeferredPyplot(ModuleType):
    """Stands in for ``matplotlib.pyplot`` until one of its attributes is used, then imports it and
    hands that over (the import system finds this module's ``__spec__`` and takes it as imported)."""

    def __init__(self, spec: Any) -> None:
        super().__init__("matplotlib.pyplot")
        self.__spec__ = spec

    def __getattr__(self, name: str) -> Any:
        if sys.modules.get("matplotlib.pyplot") is self:
            del sys.modules["matplotlib.pyplot"]
        real = importlib.import_module("matplotlib.pyplot")
        return getattr(real, name)


def _toppra() -> ModuleType:
    """toppra, imported without executing ``matplotlib.pyplot``.

    toppra imports pyplot at import time for its plotting helpers only; executing pyplot (figures,
    axes, backends) costs about as much as the rest of toppra. So unless pyplot is loaded already,
    a stand-in (:class:`_DeferredPyplot`) takes its place first: the first use of one of its
    attributes (a plot, ``matplotlib.use`` switching the backend) imports the real one.
    """
    if "toppra" not in sys.modules and "matplotlib.pyplot" not in sys.modules:
        try:
            spec = importlib.util.find_spec("matplotlib.pyplot")  # imports the matplotlib package only
        except ImportError:
            spec = None
        if spec is not None:
            sys.modules["matplotlib.pyplot"] = _DeferredPyplot(spec)
    import toppra
    import toppra.solverwrapper as wrappers

    if not hasattr(wrappers.available_solvers, "cache_info"):
        # toppra looks for its optional solvers (importlib find_spec over sys.path) at every
        # TOPPRA() construction, a retime's largest fixed cost after the solve: once per process.
        wrappers.available_solvers = functools.lru_cache(maxsize=2)(wrappers.available_solvers)
    return toppra


class RetimeError(ServiceError, ValueError):
    """A retiming request is malformed (bad scales, bad path shape, non-finite values)."""


class ToppraRetimer:
    """TOPP-RA retimer for one robot (implements :class:`bt_manip.services.base.Retimer`).

    Args:
        robot: Joint velocity/acceleration limits and the control period come from it.
        gridpoints: Number of TOPP-RA gridpoints; ``None`` lets toppra propose them from the
            path's curvature (``max_grid_error``, at least ``min_gridpoints``).
        max_grid_error: Interpolation error threshold for the proposed gridpoints (rad).
        min_gridpoints: Minimum number of proposed gridpoints.
        max_segment: Longest gridpoint interval proposed (rad of path length).
        refinements: Rounds of bisecting the gridpoint intervals where the solved profile
            exceeds a limit between gridpoints (then re-solving).
        max_deviation: Largest allowed deviation (rad, any joint) of the spline from the
            waypoints' polyline.
        tolerance: Relative excess over a limit that triggers slowing down (0.01 = 1%).
        duplicate_tolerance: Consecutive waypoints closer than this (rad, max norm) are merged.
        warm_up: Solve one small path at construction, so toppra's one-off start-up cost (~1 s:
            importing it, matplotlib and scipy, and its first solve) is paid when the services are
            built, not in the first task's planning time. Off by default, so that a process that
            never times a trajectory never pays it (benchmarks that time planning turn it on).
    """

    def __init__(self, robot: RobotModel, gridpoints: int | None = None, max_grid_error: float = 2e-4,
                 min_gridpoints: int = 40, max_segment: float = 0.2, refinements: int = 4,
                 max_deviation: float = 0.02, tolerance: float = 0.01, duplicate_tolerance: float = 1e-8,
                 warm_up: bool = False) -> None:
        self.robot = robot
        self.gridpoints = gridpoints
        self.max_grid_error = max_grid_error
        self.min_gridpoints = min_gridpoints
        self.max_segment = max_segment
        self.refinements = refinements
        self.max_deviation = max_deviation
        self.tolerance = tolerance
        self.duplicate_tolerance = duplicate_tolerance
        self._constraints: dict[tuple[bytes, bytes], list[Any]] = {}
        if warm_up:
            # toppra's first solve pays its lazy imports and set-up (~1 s); pay it here, at start-up,
            # not inside the first task's planning time.
            self.retime(np.stack([robot.home, robot.home + 0.1 * (robot.upper - robot.home)]))

    # ------------------------------------------------------------------ helpers
    def _clean(self, path: FloatArray) -> FloatArray:
        p = np.asarray(path, dtype=float)
        dof = self.robot.dof
        if p.ndim == 1 and p.shape[0] == dof:
            p = p[None]
        if p.ndim != 2 or p.shape[1] != dof or p.shape[0] < 1:
            raise RetimeError(f"path must have shape (M, {dof}) with M >= 1, got {np.shape(path)}")
        if not np.all(np.isfinite(p)):
            raise RetimeError("path contains non-finite values (nan or inf)")
        keep = [0]
        for i in range(1, len(p)):
            if np.max(np.abs(p[i] - p[keep[-1]])) > self.duplicate_tolerance:
                keep.append(i)
        if len(keep) < len(p):
            log.debug("retime: merged %d repeated waypoint(s)", len(p) - len(keep))
        return p[keep]

    @staticmethod
    def _spline(points: FloatArray):  # -> (toppra.SplineInterpolator, ss)
        ta = _toppra()
        ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        return ta.SplineInterpolator(ss, points, bc_type="not-a-knot"), ss

    def _fit(self, points: FloatArray):  # -> (spline, ss, points)
        """A spline within ``max_deviation`` of the polyline, adding waypoints where needed."""
        for _ in range(8):
            spline, ss = self._spline(points)
            t = np.linspace(0.0, 1.0, 9)[1:-1]
            s = ss[:-1, None] + t[None] * np.diff(ss)[:, None]  # (M-1, 7) inner samples per segment
            lin = points[:-1, None] + t[None, :, None] * np.diff(points, axis=0)[:, None]
            dev = np.max(np.abs(spline(s.ravel()).reshape(lin.shape) - lin), axis=(1, 2))
            bad = np.flatnonzero(dev > self.max_deviation)
            if not len(bad):
                return spline, ss, points
            # Split the offending segments at their thirds: the spline then hugs their ends.
            new = [points[0]]
            for i in range(len(points) - 1):
                if i in set(bad.tolist()):
                    d = points[i + 1] - points[i]
                    new += [points[i] + d / 3.0, points[i] + 2.0 * d / 3.0]
                new.append(points[i + 1])
            points = np.asarray(new)
        log.debug("retime: spline deviation still above %.3f rad after refinement", self.max_deviation)
        spline, ss = self._spline(points)
        return spline, ss, points

    # ------------------------------------------------------------------ API
    def retime(self, path: FloatArray, velocity_scale: float = 1.0, acceleration_scale: float = 1.0,
               gridpoints: int | None = None) -> Trajectory:
        """Time a joint path with TOPP-RA and sample it at the control rate.

        Args:
            path: (M, dof) waypoints (rad); a single (dof,) point is accepted.
            velocity_scale: Factor in (0, 1] on the velocity limits.
            acceleration_scale: Factor in (0, 1] on the acceleration limits.
            gridpoints: Overrides the retimer's gridpoint choice for this call.

        Returns:
            A :class:`Trajectory` starting and ending at rest, ``times[k] = k * control_period``;
            a path of one distinct point gives a one-sample trajectory.

        Raises:
            RetimeError: a scale outside (0, 1] or a malformed path.
            ServiceError: TOPP-RA found no parameterisation (not expected with joint limits only).
        """
        solved = self._solve(path, velocity_scale, acceleration_scale, gridpoints)
        if isinstance(solved, np.ndarray):  # a single distinct point
            z = np.zeros((1, self.robot.dof))
            return Trajectory(np.zeros(1), solved.copy(), z, z.copy())
        traj, points, vlim, alim = solved
        return self._sample(traj, points, vlim, alim)

    def continuous_duration(self, path: FloatArray, velocity_scale: float = 1.0, acceleration_scale: float = 1.0,
                            gridpoints: int | None = None) -> float:
        """Duration (s) of the timed path before sampling at the control rate (benchmarks).

        Same arguments as :meth:`retime`; includes any slow-down of the limit check.
        """
        solved = self._solve(path, velocity_scale, acceleration_scale, gridpoints)
        if isinstance(solved, np.ndarray):
            return 0.0
        traj, _, vlim, alim = solved
        return traj.duration * self._stretch(traj, vlim, alim)

    def _solve(self, path: FloatArray, velocity_scale: float, acceleration_scale: float,
               gridpoints: int | None):  # type: ignore[no-untyped-def]
        """The TOPP-RA profile (traj, points, vlim, alim), or the single point (1, dof)."""
        for name, v in (("velocity_scale", velocity_scale), ("acceleration_scale", acceleration_scale)):
            if not (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and 0.0 < v <= 1.0):
                raise RetimeError(f"{name} must be in (0, 1], got {v!r}")
        points = self._clean(path)
        if len(points) == 1:
            return points

        _toppra()
        import toppra.algorithm as algo
        import toppra.constraint as constraint

        spline, ss, points = self._fit(points)
        vlim = np.asarray(self.robot.velocity, dtype=float) * velocity_scale
        alim = np.asarray(self.robot.acceleration, dtype=float) * acceleration_scale
        n_grid = gridpoints if gridpoints is not None else self.gridpoints
        if n_grid is not None:
            grid = np.linspace(0.0, ss[-1], max(2, int(n_grid)))
        else:
            grid = self._gridpoints(spline, ss)
        key = (vlim.tobytes(), alim.tobytes())
        cons = self._constraints.get(key)
        if cons is None:  # built once per pair of limits (their construction formats every joint's limits)
            cons = [constraint.JointVelocityConstraint(np.stack([-vlim, vlim], axis=1)),
                    constraint.JointAccelerationConstraint(np.stack([-alim, alim], axis=1))]
            self._constraints[key] = cons
        for round_ in range(self.refinements + 1):
            instance = algo.TOPPRA(cons, spline, gridpoints=grid, solver_wrapper="seidel",
                                  parametrizer="ParametrizeConstAccel")
            sdd, sd, _ = instance.compute_parameterization(0.0, 0.0)
            if sd is None or sdd is None:
                raise ServiceError(f"TOPP-RA found no time parameterisation for a path of {len(points)} "
                                   f"waypoints (length {ss[-1]:.3f} rad)")
            bad = self._violations(spline, grid, np.asarray(sd), np.asarray(sdd), vlim, alim)
            log.debug("retime: round %d, %d gridpoints, %d intervals over a limit", round_, len(grid), len(bad))
            if not len(bad) or round_ == self.refinements:
                break
            grid = np.sort(np.concatenate([grid, 0.5 * (grid[bad] + grid[bad + 1])]))
        log.debug("retime: %d waypoints, %d gridpoints, %d refinement round(s)", len(points), len(grid), round_)
        return _ConstAccelTrajectory(spline, grid, np.asarray(sd)), points, vlim, alim

    def _gridpoints(self, spline, ss: FloatArray) -> FloatArray:  # type: ignore[no-untyped-def]
        """Gridpoints: the knots, intervals of at most ``max_segment``, bisected where curved.

        The criterion is toppra's ``propose_gridpoints`` one (estimated interpolation error
        0.5 |q''| ds^2 below ``max_grid_error``), evaluated for all intervals at once.
        """
        length = float(ss[-1])
        n = max(self.min_gridpoints, int(math.ceil(length / self.max_segment)) + 1)
        grid = np.unique(np.concatenate([np.linspace(0.0, length, n), ss]))
        for _ in range(10):
            d2 = np.abs(np.asarray(spline(grid, 2)))
            ds = np.diff(grid)
            err = 0.5 * np.maximum(d2[:-1], d2[1:]).max(axis=1) * ds**2
            bad = np.flatnonzero(err > self.max_grid_error)
            if not len(bad):
                break
            grid = np.sort(np.concatenate([grid, 0.5 * (grid[bad] + grid[bad + 1])]))
        return grid

    def _violations(self, spline, grid: FloatArray, sd: FloatArray, sdd: FloatArray,  # type: ignore[no-untyped-def]
                    vlim: FloatArray, alim: FloatArray) -> np.ndarray:
        """Gridpoint intervals where the constant-acceleration profile exceeds a limit inside."""
        t = np.linspace(0.0, 1.0, 7)
        ds = np.diff(grid)
        s = grid[:-1, None] + t[None] * ds[:, None]  # (G-1, 7)
        sd2 = np.maximum(sd[:-1, None] ** 2 + 2.0 * sdd[:, None] * (s - grid[:-1, None]), 0.0)
        flat = s.ravel()
        d1 = np.asarray(spline(flat, 1)).reshape(*s.shape, -1)
        d2 = np.asarray(spline(flat, 2)).reshape(*s.shape, -1)
        vel = np.abs(d1) * np.sqrt(sd2)[..., None] / vlim
        acc = np.abs(d1 * sdd[:, None, None] + d2 * sd2[..., None]) / alim
        worst = np.maximum(vel.max(axis=(1, 2)), acc.max(axis=(1, 2)))
        return np.flatnonzero(worst > 1.0 + 0.5 * self.tolerance)

    def _stretch(self, traj, vlim: FloatArray, alim: FloatArray) -> float:  # type: ignore[no-untyped-def]
        """The slow-down factor (>= 1) that keeps the profile within the limits everywhere."""
        dt = self.robot.control_period
        duration = traj.duration
        # Limits measured densely in the trajectory's own time (8 per control period); slowing
        # down by f scales velocities by 1/f and accelerations by 1/f^2 exactly.
        dense = np.linspace(0.0, duration, max(2, int(math.ceil(8 * duration / dt)) + 1))
        rv = float(np.max(np.abs(np.asarray(traj(dense, 1))) / vlim))
        ra = float(np.max(np.abs(np.asarray(traj(dense, 2))) / alim))
        stretch = 1.0
        if rv > 1.0 + 0.5 * self.tolerance or ra > 1.0 + 0.5 * self.tolerance:
            stretch = max(rv, math.sqrt(ra), 1.0)
            log.debug("retime: limits exceeded between gridpoints (velocity x%.4f, acceleration x%.4f); "
                      "slowing down by %.4f", rv, ra, stretch)
        return stretch

    def _sample(self, traj, points: FloatArray, vlim: FloatArray,  # type: ignore[no-untyped-def]
                alim: FloatArray) -> Trajectory:
        dt = self.robot.control_period
        duration = traj.duration
        stretch = self._stretch(traj, vlim, alim)
        total = duration * stretch
        k = int(math.ceil(total / dt - 1e-9)) + 1
        times = np.arange(k, dtype=np.float64) * dt
        tq = np.minimum(times, total) / stretch
        pos = np.asarray(traj(tq))
        vel = np.asarray(traj(tq, 1)) / stretch
        acc = np.asarray(traj(tq, 2)) / stretch**2
        after = times >= total
        vel[after] = 0.0
        acc[after] = 0.0
        pos[0], pos[-1] = points[0], points[-1]
        if np.max(np.abs(np.asarray(traj(duration)) - points[-1])) > 1e-6:
            raise ServiceError("retimed trajectory does not end at the path's last waypoint")
        return Trajectory(times=times, positions=pos, velocities=vel, accelerations=acc)


class _ConstAccelTrajectory:
    """A TOPP-RA profile (path velocity ``sd`` at gridpoints, constant path acceleration between
    them) evaluated vectorised: ``traj(t, order)`` gives positions (0), velocities (1) or
    accelerations (2) at times ``t`` (K,), shape (K, dof). Same model as toppra's
    ``ParametrizeConstAccel``."""

    def __init__(self, spline, grid: FloatArray, sd: FloatArray) -> None:  # type: ignore[no-untyped-def]
        self.spline = spline
        self.grid = np.asarray(grid, dtype=float)
        sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
        ds = np.diff(self.grid)
        self.sd = sd
        self.sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
        self.dt = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
        self.t0 = np.concatenate([[0.0], np.cumsum(self.dt)])
        self.duration = float(self.t0[-1])

    def __call__(self, t: FloatArray | float, order: int = 0) -> FloatArray:
        ta = np.atleast_1d(np.asarray(t, dtype=float))
        i = np.clip(np.searchsorted(self.t0, ta, side="right") - 1, 0, len(self.dt) - 1)
        tau = np.clip(ta - self.t0[i], 0.0, self.dt[i])
        sd0, sdd = self.sd[i], self.sdd[i]
        s = np.minimum(self.grid[i] + sd0 * tau + 0.5 * sdd * tau**2, self.grid[i + 1])
        if order == 0:
            out = np.asarray(self.spline(s))
        else:
            sdt = np.maximum(sd0 + sdd * tau, 0.0)
            d1 = np.asarray(self.spline(s, 1))
            out = d1 * sdt[:, None] if order == 1 else d1 * sdd[:, None] + np.asarray(self.spline(s, 2)) * (sdt**2)[:, None]
        return out if np.ndim(t) else out[0]

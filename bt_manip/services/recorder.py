"""One recorder of what a run computed and sent: planning timings and executed trajectories.

Every planning computation is timed through it (``with services.rec.timed("motion_plan"): ...``)
and every trajectory sent to the arm is noted (``services.rec.executed_trajectory(node, traj)``);
results, benchmarks, the demo and the viewer read :attr:`Recorder.timings` and
:attr:`Recorder.executed`.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from bt_manip.services.base import Trajectory


@dataclass
class Recorder:
    """Timings and executed trajectories of one services bundle, in order.

    Attributes:
        timings: (stage, seconds) of every planning computation (grasp planning, feasibility, each
            motion plan, each Cartesian path, each timing).
        executed: (node name, trajectory) of every trajectory sent to the arm.
    """

    timings: list[tuple[str, float]] = field(default_factory=list)
    executed: list[tuple[str, Trajectory]] = field(default_factory=list)

    @contextmanager
    def timed(self, stage: str) -> Iterator[None]:
        """Time the block as ``stage`` (recorded when it ends, also when it raises)."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings.append((stage, time.perf_counter() - t0))

    def add_timing(self, stage: str, seconds: float) -> None:
        """Record a planning timing measured elsewhere."""
        self.timings.append((stage, float(seconds)))

    def executed_trajectory(self, node: str, trajectory: Trajectory) -> None:
        """Note a trajectory sent to the arm by ``node``."""
        self.executed.append((node, trajectory))

    @property
    def planning_time(self) -> float:
        """Sum of every recorded timing (s)."""
        return sum(t for _, t in self.timings)

    def clear(self) -> None:
        """Forget everything recorded (a reset world)."""
        self.timings.clear()
        self.executed.clear()

"""Jobs scaled out on Ray: one actor per CPU, each with its own world and services.

A command that runs many independent jobs (benchmark scenes, planning problems, grasp-database
models) takes ``--ray`` (start a local Ray instance) or ``--ray ADDRESS`` (join a running cluster,
e.g. ``ray start --head`` on one machine and ``ray start --address HEAD:6379`` on the others; see
docs/scale_out.md) through :func:`add_ray_argument`, and runs its jobs with :func:`run_jobs`:

* ``setup(*setup_args)`` runs once in each actor and returns its state (a world, a planning
  scene and a planner, an evaluator...); ``fn(state, job)`` runs one job there. Both must be
  module-level functions of an installed package (Ray sends them by reference), and ``fn`` must
  depend on its job alone (its seed is in the job), so that any actor gives the serial answer.
* Jobs are dealt out to the actors as they become free (:class:`ray.util.ActorPool`); results
  come back to the driver as they finish, with the job's index. Only the driver writes files.

Ray is the optional extra ``ray`` (``pip install 'bt_manip[ray]'``); without it :func:`check_ray`
raises a :class:`~bt_manip.errors.BtManipError` that says what to install (exit status 2).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from bt_manip.errors import BtManipError

log = logging.getLogger(__name__)

#: What ``--ray`` without an address means.
LOCAL = "local"
#: What to install for ``--ray``.
INSTALL = "pip install 'bt_manip[ray]' (the pinned 'ray' package) on the driver and on every worker machine"


def add_ray_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--ray [ADDRESS]`` to a command's parser (``args.ray``: None, :data:`LOCAL` or the address)."""
    parser.add_argument("--ray", nargs="?", const=LOCAL, default=None, metavar="ADDRESS",
                        help="run the jobs on Ray, one actor per CPU: without ADDRESS a local Ray instance is "
                             "started (--workers CPUs, default all); with ADDRESS (HOST:PORT, or 'auto') the "
                             "cluster there is joined. Needs the 'ray' extra.")


def check_ray() -> Any:
    """The ``ray`` module.

    Raises:
        BtManipError: Ray is not installed (the message says what to install).
    """
    try:
        import ray
    except ImportError:
        raise BtManipError(f"--ray needs Ray, which is not installed: {INSTALL}") from None
    return ray


def _connect(ray: Any, address: str, workers: int | None) -> bool:
    """Start or join Ray unless this process already is connected; True when this call connected."""
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    try:
        if address == LOCAL:
            # No dashboard. Ray 2.60's own servers listen on every interface (it has no loopback-only
            # setting); its token authentication, on by default, keeps others from using them.
            ray.init(num_cpus=workers, **kwargs)
        else:
            ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise BtManipError(f"--ray {address}: cannot {'start' if address == LOCAL else 'join'} Ray: {exc}") from None
    return True


class _Worker:
    """The actor: its state from ``setup``, then jobs."""

    def __init__(self, setup: Callable[..., Any] | None, setup_args: Sequence[Any]) -> None:
        self.state = setup(*setup_args) if setup is not None else None

    def run(self, fn: Callable[[Any, Any], Any], index: int, job: Any) -> tuple[int, Any]:
        return index, fn(self.state, job)


def run_jobs(address: str, fn: Callable[[Any, Any], Any], jobs: Sequence[Any], *,
             setup: Callable[..., Any] | None = None, setup_args: Sequence[Any] = (),
             workers: int | None = None) -> Iterator[tuple[int, Any]]:
    """Run ``fn(state, job)`` for every job on Ray actors; yields ``(index, result)`` as they finish.

    Args:
        address: :data:`LOCAL` (start a local instance of ``workers`` CPUs, default all) or the
            address of a running cluster (``HOST:PORT`` or ``auto``).
        fn: One job in an actor's state.
        jobs: The jobs (sent to the actors; they must pickle).
        setup: Builds an actor's state (once per actor).
        setup_args: Its arguments.
        workers: Actors (default: one per CPU of the cluster, at most one per job).

    Raises:
        BtManipError: Ray is not installed, cannot start or cannot be joined.
    """
    ray = check_ray()
    from ray.util import ActorPool

    if not jobs:
        return
    connected = _connect(ray, address, workers)
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        n = max(1, min(workers or cpus, cpus, len(jobs)))
        actor = ray.remote(num_cpus=1)(_Worker)
        actors = [actor.remote(setup, tuple(setup_args)) for _ in range(n)]
        log.info("ray: %d actors on %d CPUs for %d jobs", n, cpus, len(jobs))
        pool = ActorPool(actors)
        yield from pool.map_unordered(lambda a, item: a.run.remote(fn, *item), list(enumerate(jobs)))
        for a in actors:
            ray.kill(a)
    finally:
        if connected:
            ray.shutdown()


def gather(address: str, fn: Callable[[Any, Any], Any], jobs: Sequence[Any], *,
           progress: Callable[[int, Any], None] | None = None, **kwargs: Any) -> list[Any]:
    """:func:`run_jobs`, collected in job order; ``progress(index, result)`` as each finishes."""
    out: list[Any] = [None] * len(jobs)
    for index, result in run_jobs(address, fn, jobs, **kwargs):
        out[index] = result
        if progress is not None:
            progress(index, result)
    return out

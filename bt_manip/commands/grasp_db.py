"""``bt-manip grasp-db build|list|show|migrate``: the grasp database of known object models.

``build`` adds or refreshes the models of the given scenes' known objects (``--scene``, default
every shipped scene) and/or named models (``--model box:0.06x0.03x0.05``, ``cylinder:0.03x0.12``,
``sphere:0.03``, ``urdf:duck_vhacd.urdf@0.7@1.5708,0``): candidates are sampled and evaluated in
physics by the grasp evaluator (entry-point group ``bt_manip.grasp_evaluators``, default ``sim``),
then written in one transaction. Progress goes to stderr; a seed makes a build reproducible.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.bench.console import progress_bar
from bt_manip.bench.scale_out import add_ray_argument
from bt_manip.errors import BtManipError


def register(sub: Any) -> None:
    p = sub.add_parser("grasp-db", help="the grasp database of known objects: build, list, show",
                       description="The grasp database (SQLite) of known object models and their precomputed "
                                   "grasps. Default file: the shipped bt_manip/data/grasps.sqlite.")
    g = p.add_subparsers(dest="grasp_db_command", metavar="ACTION")

    b = g.add_parser("build", help="evaluate grasps of the known objects of scenes (or named models) and store them",
                     description="Sample candidate grasps (antipodal pairs across the hand's opening, several "
                                 "approach directions), evaluate each with a free-floating hand in physics "
                                 "(close with the gripper's effort, lift, shake), score them, keep the cluster "
                                 "representatives of near-duplicates, and store them for the robot's hand. "
                                 "All writes happen in one transaction at the end; with --ray the models are "
                                 "evaluated on Ray actors and each is written in its own transaction as it "
                                 "arrives (docs/scale_out.md).")
    _db_arg(b)
    b.add_argument("--scene", action="append", default=None, metavar="SCENE",
                   help="a scene whose known objects to build (repeatable; default: every shipped scene "
                        "unless --model is given)")
    b.add_argument("--model", action="append", default=None, metavar="MODEL",
                   help="a model to build: box:SXxSYxSZ, cylinder:RxH, sphere:R, urdf:FILE@SCALE[@ROLL,PITCH] (m)")
    b.add_argument("--robot", default="panda", help="the robot whose hand the grasps are for (default panda)")
    b.add_argument("--hand", default=None, metavar="NAME",
                   help="check that the robot's hand_database_name is NAME (the grasps are stored under it)")
    b.add_argument("--samples", type=int, default=120, help="candidates per model (default 120)")
    b.add_argument("--seed", type=int, default=0, help="seed of the sampling (default 0)")
    b.add_argument("--evaluator", default="sim", help="grasp evaluator entry point (default sim)")
    add_ray_argument(b)
    b.add_argument("--workers", type=int, default=None,
                   help="with --ray: at most this many actors (default one per CPU; a local instance gets this many CPUs)")
    b.set_defaults(func=_build)

    ls = g.add_parser("list", help="the models with their grasp counts per hand")
    _db_arg(ls)
    ls.set_defaults(func=_list)

    sh = g.add_parser("show", help="a model and its best grasps (optionally drawn to a PNG)")
    _db_arg(sh)
    sh.add_argument("model", help="model id, name or key")
    sh.add_argument("--hand", default=None, help="hand name (default: every hand)")
    sh.add_argument("--top", type=int, default=10, help="how many grasps to list and draw (default 10)")
    sh.add_argument("--png", metavar="FILE", help="draw the model with its best grasps here")
    sh.set_defaults(func=_show)

    mg = g.add_parser("migrate", help="bring an older database file to the current schema version")
    _db_arg(mg)
    mg.set_defaults(func=_migrate)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _db_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--db", default=None, metavar="PATH",
                   help="database file or sqlite:/// URL (default: the shipped database)")


def _db(args: argparse.Namespace) -> str | Path:
    from bt_manip.services.grasp_database import DEFAULT_DB

    return args.db if args.db is not None else DEFAULT_DB


def _build(args: argparse.Namespace) -> int:
    from bt_manip.robot import load_robot
    from bt_manip.services.grasp_database import GraspDatabase, ModelRecord, build, load_evaluator

    if args.samples < 1:
        raise BtManipError(f"--samples must be at least 1, got {args.samples}")
    if getattr(args, "workers", None) is not None and args.workers < 1:
        raise BtManipError(f"--workers must be at least 1, got {args.workers}")
    robot = load_robot(args.robot)
    if args.hand is not None and args.hand != robot.hand.hand_database_name:
        raise BtManipError(f"--hand {args.hand}: robot '{robot.name}' has hand_database_name "
                           f"'{robot.hand.hand_database_name}'")
    evaluator = load_evaluator(args.evaluator)
    scenes = args.scene
    if scenes is None and not args.model:
        scenes = evaluator.default_scenes()
    models: dict[int, ModelRecord] = {}
    for s in scenes or ():
        for m in evaluator.models_of_scene(s):
            models.setdefault(m.model_id, m)
    for text in args.model or ():
        m = evaluator.model_from_text(text)
        models.setdefault(m.model_id, m)
    if not models:
        raise BtManipError("nothing to build: the scenes have no known objects and no --model was given")
    path = _db(args)
    print(f"building {len(models)} models for hand '{robot.hand.hand_database_name}' into {path} "
          f"({args.samples} samples, seed {args.seed})", file=sys.stderr, flush=True)
    t0 = time.perf_counter()

    with progress_bar(len(models) * args.samples, "candidates", "candidate") as bar:
        def progress(line: str) -> None:
            if bar.disable:
                print(line, file=sys.stderr, flush=True)
            else:
                bar.write(line, file=sys.stderr)

        def on_candidate(i: int, done: int, total: int) -> None:
            bar.update(i * args.samples + done * args.samples // max(total, 1) - bar.n)

        evaluated = None
        todo = list(models.values())
        if getattr(args, "ray", None) is not None:
            from bt_manip.bench.scale_out import check_ray, run_jobs
            from bt_manip.services.grasp_database import evaluate_job, evaluator_setup, model_seed

            check_ray()  # before the database is opened
            jobs = [(m, args.samples, model_seed(args.seed, i)) for i, m in enumerate(todo)]
            evaluated = run_jobs(args.ray, evaluate_job, jobs, setup=evaluator_setup,
                                 setup_args=(args.evaluator, args.robot), workers=args.workers)
        with GraspDatabase.open(path, writable=True, create=True) as db:
            written = build(db, todo, robot, evaluator, args.samples, args.seed, progress,
                            arguments={"scenes": scenes or [], "models": args.model or [], "robot": robot.name,
                                       "evaluator": args.evaluator}, on_candidate=on_candidate, evaluated=evaluated)
    for mid, n in written.items():
        print(f"{mid:>7}  {models[mid].name:<14} {models[mid].key:<36} {n} grasps")
    print(f"wrote {sum(written.values())} grasps of {len(written)} models to {path} in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


def _list(args: argparse.Namespace) -> int:
    from bt_manip.services.grasp_database import GraspDatabase

    with GraspDatabase.open(_db(args)) as db:
        counts = db.counts()
        models = db.models()
        print(f"{db.path}: schema version {db.version}, {len(models)} models, hands: "
              f"{', '.join(h.name for h in db.hands()) or 'none'}")
        for m in models:
            per_hand = counts.get(m.model_id, {})
            text = ", ".join(f"{h}: {n} grasps ({r} cluster reps)" for h, (n, r) in sorted(per_hand.items())) or "no grasps"
            print(f"{m.model_id:>7}  {m.name:<14} {m.key:<36} {text}")
    return 0


def _show(args: argparse.Namespace) -> int:
    from bt_manip.services.grasp_database import GraspDatabase, clearance_bits

    with GraspDatabase.open(_db(args)) as db:
        m = db.model(args.model)
        hands = [args.hand] if args.hand else [h.name for h in db.hands()]
        print(f"model {m.model_id}: {m.name}  {m.key}  shape {m.shape} {list(m.dimensions)}"
              + (f" mesh {m.mesh} scale {m.scale}" if m.shape == "mesh" else "") + f"  resting {list(m.resting)}")
        best: list[Any] = []
        for h in hands:
            grasps = db.grasps(m.model_id, h)
            reps = [g for g in grasps if g.cluster_rep]
            print(f"hand {h}: {len(grasps)} grasps, {len(reps)} cluster representatives")
            for i, g in enumerate(reps[: args.top]):
                a = g.pose.rotation[:, 2]
                bits = clearance_bits(g)
                clear = f"  clear among neighbours {bits[0].bit_count() / bits[1]:.0%}" if bits else ""
                print(f"  {i + 1:>2}. quality {g.quality:.3f}  position {np.round(g.pose.p, 4).tolist()}  "
                      f"approach {np.round(a, 2).tolist()}  slip {g.evaluation.get('slip_m', '?')} m{clear}")
            if not best:
                best = reps[: args.top]
        if args.png:
            print(f"wrote {draw(m, best, png_path(args.png, m.name))}")
    return 0


def _migrate(args: argparse.Namespace) -> int:
    from bt_manip.services.grasp_database import GraspDatabase

    with GraspDatabase.open(_db(args), writable=True) as db:
        print(f"{db.path}: schema version {db.version}")
    return 0


def png_path(arg: str, name: str) -> Path:
    """Where ``--png ARG`` writes: ``ARG/NAME.png`` for a directory (or a path ending in '/'), else
    ``ARG`` with ``.png`` added when it has no suffix (matplotlib would add it unasked)."""
    p = Path(arg)
    if p.is_dir() or arg.endswith(("/", os.sep)):
        return p / f"{name}.png"
    return p if p.suffix else p.with_suffix(".png")


def draw(model: Any, grasps: list[Any], path: str | Path) -> Path:
    """Draw ``model`` with ``grasps`` into the PNG file ``path``; returns it."""
    """A PNG of the model (its frame) and grasps drawn as parallel-gripper glyphs, best darkest."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    d = model.dimensions
    if model.shape == "box":
        hx, hy, hz = (v / 2 for v in d)
        corners = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
        for i in range(8):
            for j in range(i + 1, 8):
                if np.sum(np.abs(corners[i] - corners[j]) > 1e-9) == 1:
                    ax.plot(*corners[[i, j]].T, color="tab:blue")
        size = max(d)
    elif model.shape == "cylinder":
        r, h = d
        t = np.linspace(0, 2 * np.pi, 40)
        for z in (-h / 2, h / 2):
            ax.plot(r * np.cos(t), r * np.sin(t), np.full_like(t, z), color="tab:blue")
        for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            ax.plot([r * np.cos(a)] * 2, [r * np.sin(a)] * 2, [-h / 2, h / 2], color="tab:blue")
        size = max(2 * r, h)
    elif model.shape == "sphere":
        r = d[0]
        u, v = np.mgrid[0:2 * np.pi:20j, 0:np.pi:10j]
        ax.plot_wireframe(r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v), color="tab:blue",
                          linewidth=0.5)
        size = 2 * r
    else:
        ax.scatter([0], [0], [0], color="tab:blue")
        size = 0.1
    cmap = plt.get_cmap("autumn")
    for k, g in enumerate(reversed(grasps)):
        rank = len(grasps) - 1 - k
        col = cmap(rank / max(1, len(grasps)))
        rot, o = g.pose.rotation, g.pose.p
        b, c, a = rot[:, 0], rot[:, 1], rot[:, 2]
        half = 0.04
        palm = o - 0.045 * a
        tips = [o + s * half * c for s in (-1, 1)]
        bases = [palm + s * half * c for s in (-1, 1)]
        ax.plot(*np.array([bases[0], bases[1]]).T, color=col, linewidth=2)
        for base, tip in zip(bases, tips, strict=True):
            ax.plot(*np.array([base, tip]).T, color=col, linewidth=2)
        ax.plot(*np.array([palm, palm - 0.04 * a]).T, color=col, linewidth=1)
        del b
    lim = 0.5 * size + 0.09
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{model.name} ({model.key}): best {len(grasps)} grasps")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100, format="png")
    plt.close(fig)
    return out

"""``bt-manip demo``: build a scene, perceive it, write what was seen.

Writes ``DIR/perception.json`` (each object's collision name, point count, centroid and fitted
collision shape; the timings) and ``DIR/scene.png`` (the scene camera's image), and prints where
they are. The world is reached only through the backend (``load_backend("sim")``).
"""

from __future__ import annotations

import argparse
import json
import struct
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.backend import Session, load_backend
from bt_manip.msgs import to_dict

DEFAULT_SCENE = "tabletop_mixed"


def write_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as an 8-bit RGB PNG (zlib, no other dependency)."""
    img = np.ascontiguousarray(rgb, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got {img.shape}")
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) \
        + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    Path(path).write_bytes(png)


def perception_summary(session: Session) -> dict[str, Any]:
    """What the session's perception sees now, as plain data (positions in m)."""
    t0 = time.perf_counter()
    result = session.services.perception.perceive()
    perceive_s = time.perf_counter() - t0
    shapes = {co.name: co for co in result.collision_objects}
    objects = []
    for obj in result.objects:
        pts = np.asarray(obj.cluster.points, dtype=float).reshape(-1, 3)
        co = shapes.get(obj.collision_name)
        objects.append({
            "collision_name": obj.collision_name,
            "frame": obj.reference_frame_id,
            "point_count": int(len(pts)),
            "centroid": [round(float(v), 4) for v in pts.mean(axis=0)] if len(pts) else None,
            "models": [{"model_id": m.model_id, "pose": to_dict(m.pose)} for m in obj.potential_models],
            "collision_object": None if co is None else to_dict(co),
        })
    return {
        "support_surface": result.support_surface,
        "objects": objects,
        "collision_objects": [to_dict(co) for co in result.collision_objects],
        "perceive_s": round(perceive_s, 4),
    }


def run_demo(out: str | Path, scene: str = DEFAULT_SCENE, seed: int = 0, gui: bool = False,
             backend: str = "sim") -> dict[str, Any]:
    """Open the scene, perceive it, and write ``perception.json`` and ``scene.png`` into ``out``.

    Returns:
        The summary written to ``perception.json``, plus ``files`` (the paths written).
    """
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    session = load_backend(backend)(scene, seed=seed, gui=gui)
    open_s = time.perf_counter() - t0
    try:
        summary: dict[str, Any] = {"scene": session.scene_name, "seed": seed}
        summary.update(perception_summary(session))
        t1 = time.perf_counter()
        image = session.render(640, 480)
        render_s = time.perf_counter() - t1
        summary["ground_truth"] = {name: to_dict(p) for name, p in session.object_poses().items()}
        summary["timing"] = {"open_session_s": round(open_s, 4), "perceive_s": summary.pop("perceive_s"),
                             "render_s": round(render_s, 4)}
    finally:
        session.close()
    json_path = out_dir / "perception.json"
    png_path = out_dir / "scene.png"
    json_path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    write_png(png_path, image)
    summary["files"] = {"perception": str(json_path), "image": str(png_path)}
    return summary


def _main(args: argparse.Namespace) -> int:
    summary = run_demo(args.out, scene=args.scene, seed=args.seed, gui=args.gui)
    print(f"scene {summary['scene']}: perceived {len(summary['objects'])} objects "
          f"in {summary['timing']['perceive_s']:.3f} s")
    for obj in summary["objects"]:
        kind = f"model {obj['models'][0]['model_id']}" if obj["models"] else "unknown"
        print(f"  {obj['collision_name']:<10} {obj['point_count']:5d} points  centroid {obj['centroid']}  ({kind})")
    print(f"wrote {summary['files']['perception']}")
    print(f"wrote {summary['files']['image']}")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``demo`` sub-command."""
    p = subparsers.add_parser("demo", help="build a scene, perceive it, write a JSON summary and a camera image",
                              description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--out", default="out", metavar="DIR", help="output directory (default: out)")
    p.add_argument("--scene", default=DEFAULT_SCENE,
                   help=f"scene file or shipped scene name (default: {DEFAULT_SCENE})")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--gui", action="store_true", help="open a pybullet window (needs a display)")
    p.set_defaults(func=_main)

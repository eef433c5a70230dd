"""The demo's pictures: the camera projection puts marks on the objects, marks and a scale are drawn."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import image as mpimg

from bt_manip.backend import load_backend
from bt_manip.commands.demo import mark_picture


def test_projection_lands_on_the_object_and_the_scale_is_plausible() -> None:
    with load_backend("sim")("tabletop") as session:
        rgb = session.render(640, 480)
        box = session.object_poses()["box1"]
        u, v = session.project(np.asarray(box.position).reshape(1, 3), 640, 480)[0]
        r, g, b = rgb[int(round(v)), int(round(u))].astype(int)
        assert r > 120 and r > 2 * g and r > 2 * b, (u, v, (r, g, b))  # the red box
        p = np.asarray(box.position)
        (a, b2) = session.project(np.stack([p, p + [0.1, 0.0, 0.0]]), 640, 480)
        assert 15 < np.hypot(*(b2 - a)) < 150  # 10 cm at the table, in pixels


def test_marks_legend_and_scale_bar_are_drawn(tmp_path: Path) -> None:
    img = np.full((480, 640, 3), 128, dtype=np.uint8)
    out = tmp_path / "marked.png"
    mark_picture(out, img, [("target", (320.0, 240.0), "red", "o"), ("place 1", (200.0, 200.0), "tab:cyan", "X")],
                 ((100.0, 100.0), (150.0, 100.0)), "title")
    back = (mpimg.imread(out)[:, :, :3] * 255).astype(int)
    assert back.shape == (480, 640, 3)
    ring = back[225:256, 305:336].reshape(-1, 3)
    assert any(r > 200 and g < 60 and b < 60 for r, g, b in ring)  # the red ring around the target
    bar = back[480 - 24, 22:68]
    assert (bar.max(axis=1) < 40).all()  # the 50 px scale bar, black
    assert (back[480 - 24, 80:84] > 100).any()
    legend = back[330:480, 420:640]
    assert (legend > 225).all(axis=2).sum() > 2000  # the legend's (nearly opaque) white box

"""The bench's ``known`` kind: known targets among neighbours, unknown shapes apart from the known models."""

from __future__ import annotations

import math

import numpy as np

from bt_manip.bench.scenes import KNOWN_MODELS, UNKNOWN_MARGIN, like_known, random_scene


def test_known_scenes_mix_known_targets_and_unknown_neighbours() -> None:
    walls = 0
    for i in range(40):
        scene = random_scene(np.random.default_rng([3, i]), "known", i)
        objs = scene.data["objects"]
        target = objs[0]
        assert target["known"] and any(target["shape"] == m["shape"] for _, m, _ in KNOWN_MODELS)
        assert 2 <= len(objs) <= 4
        for o in objs[1:]:
            assert o.get("known", False) == like_known(o)  # an unknown neighbour is no known shape
        # the first neighbour 2 to 5 cm from the target (bounding circles)
        d = math.dist(target["xy"], objs[1]["xy"])
        assert d < 0.035 + 0.08 + 0.05
        walls += bool(scene.data["obstacles"])
    assert 5 < walls < 35


def test_like_known_is_within_the_margin_only() -> None:
    assert like_known({"shape": "box", "size": [0.03, 0.06, 0.05]})  # the block, turned
    assert not like_known({"shape": "box", "size": [0.06, 0.03, 0.05 + UNKNOWN_MARGIN]})
    assert like_known({"shape": "cylinder", "radius": 0.031, "height": 0.11})
    assert not like_known({"shape": "cylinder", "radius": 0.03 - UNKNOWN_MARGIN, "height": 0.12})
    assert not like_known({"shape": "sphere", "radius": 0.03})

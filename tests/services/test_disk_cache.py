"""The disk cache of compiled tables: the kinematics' chain tables and the planning scene's
self-collision grids, hit, miss, corrupt, stale and disabled entries."""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from bt_manip.services import disk_cache
from bt_manip.services.collision import PybulletPlanningScene
from bt_manip.services.kinematics import TorchKinematics


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty cache folder of this test, caching on."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(disk_cache.ENV_DIR, str(folder))
    monkeypatch.delenv(disk_cache.ENV_DISABLE, raising=False)
    return folder


def entries(folder: Path, kind: str) -> list[Path]:
    return sorted(folder.glob(f"{kind}-*.npz"))


def no_compile(self: TorchKinematics) -> None:
    raise AssertionError("the chain was compiled although its tables are cached")


def test_cache_dir_follows_xdg(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv(disk_cache.ENV_DIR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert disk_cache.cache_dir() == tmp_path / "xdg" / "bt_manip"
    monkeypatch.setenv(disk_cache.ENV_DIR, str(tmp_path / "mine"))
    assert disk_cache.cache_dir() == tmp_path / "mine"


def test_chain_tables_miss_then_hit(cache: Path, robot, monkeypatch: pytest.MonkeyPatch) -> None:
    built = TorchKinematics(robot)
    assert len(entries(cache, "chain")) == 1
    monkeypatch.setattr(TorchKinematics, "_compile", no_compile)
    loaded = TorchKinematics(robot)
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, size=(20, robot.dof))
    np.testing.assert_array_equal(loaded.fk(q), built.fk(q))
    assert loaded.link_names == built.link_names
    target = built.fk(q[:5])
    np.testing.assert_array_equal(loaded.ik(target).solutions, built.ik(target).solutions)
    # the torch chain is still there for whoever asks
    assert tuple(loaded.chain.get_joint_parameter_names()) == tuple(robot.arm_joints)


def test_corrupt_chain_entry_is_rebuilt(cache: Path, robot, caplog: pytest.LogCaptureFixture) -> None:
    reference = TorchKinematics(robot)
    (entry,) = entries(cache, "chain")
    entry.write_bytes(b"PK\x03\x04 not a zip file at all")
    with caplog.at_level(logging.WARNING, logger="bt_manip.services.disk_cache"):
        kin = TorchKinematics(robot)
    assert "unreadable" in caplog.text and "rebuilding" in caplog.text
    np.testing.assert_array_equal(kin.fk(robot.home), reference.fk(robot.home))
    assert disk_cache.load("chain", kin._cache_key(), ("static",)) is not None  # written anew


def test_stale_and_misfit_chain_entries_are_rebuilt(cache: Path, robot, caplog: pytest.LogCaptureFixture) -> None:
    kin = TorchKinematics(robot)
    key = kin._cache_key()
    (entry,) = entries(cache, "chain")
    # an entry at this key's file written for another key (a digest collision or a hand-copied file)
    other = disk_cache.store("chain", {**key, "tip": "elsewhere"}, kin._tables())
    assert other is not None
    shutil.copy(other, entry)
    with caplog.at_level(logging.WARNING):
        TorchKinematics(robot)
    assert "written for another key" in caplog.text
    # tables of the right key but the wrong shapes
    caplog.clear()
    disk_cache.store("chain", key, {**kin._tables(), "static": np.zeros((3, 4, 4))})
    with caplog.at_level(logging.WARNING):
        again = TorchKinematics(robot)
    assert "do not fit" in caplog.text
    np.testing.assert_array_equal(again.fk(robot.home), kin.fk(robot.home))


def test_an_edited_urdf_is_a_miss(cache: Path, robot, tmp_path: Path) -> None:
    TorchKinematics(robot)
    copy = tmp_path / "robot" / robot.urdf_path.name
    shutil.copytree(robot.urdf_path.parent, copy.parent)
    copy.write_text(copy.read_text() + "\n<!-- edited -->\n")
    TorchKinematics(dataclasses.replace(robot, urdf_path=copy))
    assert len(entries(cache, "chain")) == 2
    # a collision mesh is part of the URDF's digest too
    before = disk_cache.urdf_digest(copy)
    mesh = next((copy.parent / "meshes" / "collision").glob("*.obj"))
    mesh.write_text(mesh.read_text() + "\n# edited\n")
    assert disk_cache.urdf_digest(copy) != before


def test_disabled_cache_neither_reads_nor_writes(cache: Path, robot, monkeypatch: pytest.MonkeyPatch) -> None:
    TorchKinematics(robot, cache=False)
    assert not cache.exists()
    monkeypatch.setenv(disk_cache.ENV_DISABLE, "1")
    TorchKinematics(robot)
    assert not cache.exists()
    monkeypatch.setenv(disk_cache.ENV_DISABLE, "0")
    TorchKinematics(robot)
    assert len(entries(cache, "chain")) == 1


def test_unwritable_cache_folder_is_logged(tmp_path: Path, robot, monkeypatch: pytest.MonkeyPatch,
                                           caplog: pytest.LogCaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file where the folder should be")
    monkeypatch.setenv(disk_cache.ENV_DIR, str(blocker / "cache"))
    monkeypatch.delenv(disk_cache.ENV_DISABLE, raising=False)
    with caplog.at_level(logging.WARNING):
        kin = TorchKinematics(robot)
    assert "cannot write the cache entry" in caplog.text
    assert kin.fk(robot.home).shape == (4, 4)


def test_self_grids_miss_then_hit(cache: Path, robot, monkeypatch: pytest.MonkeyPatch) -> None:
    built = PybulletPlanningScene(robot)
    try:
        assert len(entries(cache, "self_grids")) == 1

        def no_grids(*args: object) -> None:
            raise AssertionError("the self-collision grids were recomputed although they are cached")

        monkeypatch.setattr(PybulletPlanningScene, "_self_grids", no_grids)
        loaded = PybulletPlanningScene(robot)
        try:
            assert loaded._grids.keys() == built._grids.keys() and built._grids
            for k, g in built._grids.items():
                h = loaded._grids[k]
                assert (h.j1, h.j2) == (g.j1, g.j2)
                np.testing.assert_array_equal(h.lo, g.lo)
                np.testing.assert_array_equal(h.width, g.width)
                np.testing.assert_array_equal(h.maybe, g.maybe)
            q = np.random.default_rng(3).uniform(robot.lower, robot.upper, size=(300, robot.dof))
            assert [loaded.valid(x) for x in q] == [built.valid(x) for x in q]
        finally:
            loaded.close()
    finally:
        built.close()


def test_corrupt_grid_entry_is_rebuilt(cache: Path, robot, caplog: pytest.LogCaptureFixture) -> None:
    PybulletPlanningScene(robot).close()
    (entry,) = entries(cache, "self_grids")
    entry.write_bytes(entry.read_bytes()[:200])  # torn
    with caplog.at_level(logging.WARNING):
        scene = PybulletPlanningScene(robot)
    scene.close()
    assert "unreadable" in caplog.text
    assert disk_cache.load("self_grids", _grid_key_of(entry), ("pairs", "joints")) is not None  # whole again


def _grid_key_of(entry: Path) -> dict[str, object]:
    with np.load(entry) as npz:
        key = json.loads(str(npz["__key__"]))
    key.pop("format")
    return key

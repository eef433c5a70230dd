"""The sim backend's session: services wired, the planning scene filled from perception only."""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator

import numpy as np
import pytest

from bt_manip.backend import Session, load_backend
from bt_manip.errors import SceneError, ServiceError
from bt_manip.services.defaults import DEFAULT_SERVICES, missing_services
from sim_world.backend import SimSession, open_session

MISSING = [m for _, m, _, _ in DEFAULT_SERVICES if importlib.util.find_spec(m) is None]
needs_planning_scene = pytest.mark.skipif(
    importlib.util.find_spec("bt_manip.services.collision") is None,
    reason="bt_manip.services.collision (PybulletPlanningScene) has not landed yet")


@pytest.fixture(scope="module")
def session() -> Iterator[SimSession]:
    s = open_session("tabletop_mixed", seed=0)
    yield s
    s.close()


def test_the_entry_point_opens_a_session(session: SimSession) -> None:
    assert load_backend("sim") is open_session
    assert isinstance(session, Session)
    assert session.scene_name == "tabletop_mixed"
    s = session.services
    assert s.robot.name == "panda" and s.perception is not None
    assert type(s.database_planner).__name__ == "DatabaseGraspPlanner"  # the shipped grasp database


@pytest.mark.skipif(bool(MISSING), reason=f"service modules not landed yet: {', '.join(MISSING)}")
def test_every_default_service_is_wired(session: SimSession) -> None:
    assert missing_services(session.services) == []
    for field, _, cls, _ in DEFAULT_SERVICES:
        assert type(getattr(session.services, field)).__name__ == cls


@needs_planning_scene
def test_planning_scene_holds_what_perception_saw(session: SimSession) -> None:
    ps = session.services.scene
    assert set(ps.object_names()) == {"box1", "can", "ball", "duck", "table"}
    assert session.last_perception is not None
    for co in session.last_perception.collision_objects:
        pose = ps.object_pose(co.name)
        assert np.allclose(pose.p, co.pose.p, atol=1e-6), co.name
    fitted = {c.name: c for c in session.last_perception.collision_objects}["box1"]
    truth = session.object_poses()["box1"]
    assert fitted.shape == "box" and not np.allclose(fitted.pose.p, truth.p, atol=1e-5)  # belief, not truth


@needs_planning_scene
def test_refresh_forgets_objects_no_longer_seen(session: SimSession) -> None:
    session.world.set_object_pose("ball", session.world.object_pose("ball").translated([0, 0, -5.0]))
    try:
        seen = session.refresh_planning_scene()
        assert "ball" not in session.services.scene.object_names()
        assert "ball" not in {o.collision_name for o in seen.objects}
    finally:
        session.world.set_object_pose("ball", session.world.object_pose("ball").translated([0, 0, 5.0]))
    session.refresh_planning_scene()
    assert "ball" in session.services.scene.object_names()


def test_ground_truth_and_render(session: SimSession) -> None:
    poses = session.object_poses()
    assert set(poses) == {"box1", "can", "ball", "duck"}
    assert poses["box1"].position == pytest.approx((0.5, 0.12, 0.05), abs=3e-3)
    img = session.render(160, 120)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and img.std() > 10


def test_bad_scene_and_options_are_clear_errors() -> None:
    with pytest.raises(SceneError, match="unknown scene 'nope'"):
        open_session("nope")
    with pytest.raises(ServiceError, match="unknown sim backend option 'depth_nois'; valid options: "):
        open_session("tabletop", options={"depth_nois": 0.1})

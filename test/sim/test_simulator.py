import math

import numpy as np
import pytest

from dgn_ros.paths import data_dir
from dgn_ros.sim.config import SimulatorConfig
from dgn_ros.sim.house import AssetIndex, load_houses, parse_house
from dgn_ros.sim.scene import wall_pieces
from dgn_ros.sim.simulator import HouseSimulator, SimulatorError, intrinsics
from dgn_ros.sim.textures import asset_texture
from helpers import TEST_ASSETS, box_object, rect_house

SMALL = SimulatorConfig(width=64, height=48)


@pytest.fixture(scope="module")
def empty_room():
    sim = HouseSimulator(parse_house(rect_house(), 0, TEST_ASSETS), SMALL)
    yield sim
    sim.close()


@pytest.fixture(scope="module")
def real_house():
    (_, house), = list(load_houses(data_dir() / "houses" / "single-room.jsonl.gz",
                                   AssetIndex.load(), indices={0}))
    sim = HouseSimulator(house, SMALL)
    yield sim
    sim.close()


def test_render_shapes_and_types(real_house):
    real_house.reset()
    f = real_house.render()
    assert f.rgb.shape == (48, 64, 3) and f.rgb.dtype == np.uint8
    assert f.depth_m.shape == (48, 64) and f.depth_m.dtype == np.float32
    assert f.instance_ids.shape == (48, 64) and f.instance_ids.dtype == np.int32
    assert f.instance_ids.min() >= -1
    assert set(np.unique(f.instance_ids)) - {-1} <= set(real_house.instances)
    np.testing.assert_allclose(f.K, intrinsics(64, 48, 90.0))
    assert f.K[0, 0] == pytest.approx(32.0)  # 90° hfov: f = W / 2
    assert f.T_map_camera[2, 3] == pytest.approx(SMALL.camera_height_m)


def test_depth_at_centre_equals_distance_to_known_wall(empty_room):
    # room [0,4]², robot at (2,2) facing +x: the wall's inner face is at x = 4 - thickness
    empty_room.set_pose(2.0, 2.0, 0.0)
    f = empty_room.render()
    expected = 4.0 - SMALL.wall_thickness_m - 2.0
    centre = f.depth_m[23:25, 31:33]
    np.testing.assert_allclose(centre, expected, atol=2e-3)
    # facing +y (yaw 90° CCW) the far wall is at y = 4 - t, too
    empty_room.set_pose(2.5, 1.0, math.pi / 2)
    f = empty_room.render()
    np.testing.assert_allclose(f.depth_m[23:25, 31:33], 4.0 - SMALL.wall_thickness_m - 1.0,
                               atol=2e-3)
    # the optical z axis points along the robot's heading, y down
    np.testing.assert_allclose(f.T_map_camera[:3, 2], [0, 1, 0], atol=1e-9)
    np.testing.assert_allclose(f.T_map_camera[:3, 1], [0, 0, -1], atol=1e-9)


def test_depth_matches_mujoco_ray_in_real_house(real_house):
    import mujoco

    real_house.reset()
    f = real_house.render()
    T = f.T_map_camera
    geomgroup = np.array([1, 1, 1, 0, 1, 1], np.uint8)
    geomid = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(real_house.model, real_house.data, T[:3, 3], T[:3, 2], geomgroup, 1, -1,
                         geomid)
    h, w = f.depth_m.shape
    # the image centre sits between pixels: average the four around it
    d = float(f.depth_m[h // 2 - 1:h // 2 + 1, w // 2 - 1:w // 2 + 1].mean())
    assert d == pytest.approx(dist, abs=0.02)


def test_instance_ids_and_categories():
    rec = rect_house(objects=[box_object("Test_Box_1", 3.0, 2.0, 0.5, oid="a"),
                              box_object("Test_Box_2", 2.0, 3.5, 0.5, oid="b")])
    with HouseSimulator(parse_house(rec, 0, TEST_ASSETS), SMALL) as sim:
        sim.set_pose(2.0, 2.0, 0.0)
        f = sim.render()
        assert f.instance_ids[24, 32] == 0 and sim.instances[0].object_type == "Chair"
        # front face of the 0.5 m box centred at x = 3 is at x = 2.75
        assert f.depth_m[23:25, 31:33].mean() == pytest.approx(0.75, abs=2e-3)
        assert f.instance_ids[0, 0] == -1  # wall/ceiling corner: structure, not an instance
        # the same asset looks the same, two assets of one category differ
        assert np.array_equal(asset_texture("Test_Box_1"), asset_texture("Test_Box_1"))
        assert not np.array_equal(asset_texture("Test_Box_1"), asset_texture("Test_Box_2"))


def test_actions_move_turn_and_collide(empty_room):
    sim = empty_room
    sim.reset((2.0, 2.0, 0.0))
    assert sim.step("MoveAhead") and sim.pose[:2] == pytest.approx((2.25, 2.0))
    assert sim.step("MoveLeft") and sim.pose[:2] == pytest.approx((2.25, 2.25))
    assert sim.step("MoveRight") and sim.pose[:2] == pytest.approx((2.25, 2.0))
    assert sim.step("RotateLeft") and sim.pose[2] == pytest.approx(math.pi / 2)
    assert sim.step("MoveAhead") and sim.pose[:2] == pytest.approx((2.25, 2.25))
    assert sim.step("RotateRight") and sim.step("RotateRight") and \
        sim.pose[2] == pytest.approx(-math.pi / 2)
    assert not sim.step("Done")
    # walk into the x = 4 wall: with radius 0.2 and thickness 0.04 the last free x is 3.75
    sim.reset((3.5, 2.0, 0.0))
    assert sim.step("MoveAhead") and sim.pose[0] == pytest.approx(3.75)
    assert not sim.step("MoveAhead") and sim.pose[0] == pytest.approx(3.75)
    with pytest.raises(SimulatorError, match="unknown action"):
        sim.step("Fly")


def test_collision_with_objects_and_bad_start():
    rec = rect_house(objects=[box_object("Test_Box_1", 3.0, 2.0, 0.5)])
    with HouseSimulator(parse_house(rec, 4, TEST_ASSETS), SMALL) as sim:
        assert not sim.is_free(3.0, 2.0)
        assert not sim.is_free(2.6, 2.0)  # 0.2 m radius reaches the box face at 2.75
        assert sim.is_free(2.5, 2.0)
        assert not sim.is_free(5.0, 2.0)  # off the floor
        assert not sim.set_pose(3.0, 2.0, 0.0) and sim.pose[:2] != (3.0, 2.0)
        with pytest.raises(SimulatorError, match="house 4.*collision"):
            sim.reset((3.0, 2.0, 0.0))
        # continuous motion stops short of the box
        sim.reset((2.0, 2.0, 0.0))
        assert sim.apply_velocity(0.2, 0.0, 1.0) and sim.pose[0] == pytest.approx(2.2)
        assert not sim.apply_velocity(0.5, 0.0, 1.0)
        assert sim.apply_velocity(0.0, 0.5, 1.0) and sim.pose[2] == pytest.approx(0.5)


def test_door_hole_cuts_the_wall():
    door = {"id": "door|1", "wall0": "wall|1|0", "wall1": "wall|1|0",
            "holePolygon": [{"x": 1.0, "y": 0, "z": 0}, {"x": 2.0, "y": 2.0, "z": 0}]}
    house = parse_house(rect_house(doors=[door]), 0, TEST_ASSETS)
    wall = next(w for w in house.walls if w.wall_id == "wall|1|0")
    pieces = wall_pieces(wall)
    assert (0.0, 1.0, 0.0, 2.5) in [tuple(round(v, 6) for v in p) for p in pieces]
    assert (1.0, 2.0, 2.0, 2.5) in [tuple(round(v, 6) for v in p) for p in pieces]
    assert (2.0, 4.0, 0.0, 2.5) in [tuple(round(v, 6) for v in p) for p in pieces]


def test_one_pass_depth_and_segmentation_equal_mujocos_two_modes(real_house):
    """The frame's depth and segmentation come from one render pass; mujoco.Renderer's own
    depth and segmentation modes, two passes, must give the same pixels."""
    from dgn_ros.sim.simulator import depth_and_segmentation

    real_house.reset()
    for yaw in (0.0, 1.3, 2.9):
        x, y, _ = real_house.pose
        real_house.set_pose(x, y, yaw, check=False)
        renderer = real_house._get_renderer()
        renderer.update_scene(real_house.data, camera=real_house.scene.camera_id,
                              scene_option=real_house._option)
        depth, seg = depth_and_segmentation(renderer)
        ref_depth, ref_seg = real_house._depth_and_segmentation_apart(renderer)
        assert depth.dtype == ref_depth.dtype == np.float32 and seg.dtype == ref_seg.dtype
        np.testing.assert_array_equal(depth, ref_depth)
        np.testing.assert_array_equal(seg, ref_seg)
        assert (seg[..., 0] >= 0).any() and (depth > 0).any()

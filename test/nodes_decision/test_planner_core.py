"""In-process tests of the planner node's pieces: the pure-pursuit controller on a kinematic
unicycle model, A* planning on a grid, the nav_msgs/OccupancyGrid conversion."""

import math

import numpy as np
import pytest

from dgn_ros.core.config import load_config
from dgn_ros.core.occupancy import OccupancyGrid
from dgn_ros.nodes.planner_node import PlanError, PurePursuit, grid_to_msg, plan_on_grid


def simulate(ctrl: PurePursuit, pose, dt=0.05, steps=2000):
    """Integrate a unicycle under the controller; returns the trajectory and the final pose."""
    x, y, yaw = pose
    traj = [(x, y)]
    for _ in range(steps):
        v, w, done = ctrl.command(x, y, yaw)
        assert abs(v) <= ctrl.max_linear + 1e-9 and abs(w) <= ctrl.max_angular + 1e-9
        if done:
            return traj, (x, y, yaw), True
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw += w * dt
        traj.append((x, y))
    return traj, (x, y, yaw), False


def distance_to_polyline(p, pts):
    best = float("inf")
    for a, b in zip(pts[:-1], pts[1:]):
        a, b, q = np.asarray(a, float), np.asarray(b, float), np.asarray(p, float)
        ab = b - a
        t = np.clip(np.dot(q - a, ab) / np.dot(ab, ab), 0, 1)
        best = min(best, float(np.linalg.norm(a + t * ab - q)))
    return best


def test_pure_pursuit_follows_an_l_shaped_path_and_stops_at_the_end():
    path = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)]
    ctrl = PurePursuit(max_linear=0.3, max_angular=1.0, lookahead=0.3, goal_tolerance=0.1)
    ctrl.set_path(path)
    traj, (x, y, _), done = simulate(ctrl, (0.0, 0.0, 0.0))
    assert done
    assert math.hypot(x - 2.0, y - 2.0) <= 0.1 + 1e-6
    # never strays far from the path (the corner is cut by at most about the lookahead)
    assert max(distance_to_polyline(p, path) for p in traj) < 0.3
    assert not ctrl.active and ctrl.command(x, y, 0.0) == (0.0, 0.0, True)


def test_pure_pursuit_turns_in_place_towards_a_path_behind():
    ctrl = PurePursuit(lookahead=0.4)
    ctrl.set_path([(0.0, 0.0), (-2.0, 0.0)])
    v, w, done = ctrl.command(0.0, 0.0, 0.0)  # facing away from the path
    assert not done and v == 0.0 and abs(w) == pytest.approx(ctrl.max_angular)
    _, (x, y, _), done = simulate(ctrl, (0.0, 0.0, 0.0))
    assert done and math.hypot(x + 2.0, y) <= ctrl.goal_tolerance + 1e-6


def test_no_path_means_stand_still():
    assert PurePursuit().command(1.0, 2.0, 0.3) == (0.0, 0.0, True)


def wall_grid():
    """A free 4 m x 4 m square with a wall at x = 1 from y = -2 to y = 1."""
    cfg = load_config().grid
    grid = OccupancyGrid.around(0.0, 0.0, cfg)
    xs, ys = np.meshgrid(np.arange(-2, 2, 0.05), np.arange(-2, 2, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    wall = np.stack([np.full(60, 1.0), np.linspace(-2, 1, 60)], 1)
    for _ in range(5):
        grid.mark_obstacles(wall)
    return grid


def test_plan_on_grid_goes_around_the_wall():
    grid = wall_grid()
    xy, length, actions = plan_on_grid(grid, (0.0, 0.0, 0.0), (1.8, 0.0), 0.2, 0.15, False,
                                       0.25, 90.0, True, 400)
    assert np.allclose(xy[0], (0.0, 0.0))
    assert math.hypot(xy[-1][0] - 1.8, xy[-1][1]) <= 0.2
    assert max(xy[:, 1]) > 1.0       # the detour passes the wall's end at y = 1
    assert length > 2.5              # straight line would be 1.8 m
    assert actions and set(actions) <= {"MoveAhead", "MoveLeft", "MoveRight", "MoveBack",
                                         "RotateLeft", "RotateRight"}


def test_plan_on_grid_without_a_way_raises():
    grid = wall_grid()
    ring = [(1.5 + 0.6 * math.cos(a), 0.6 * math.sin(a)) for a in np.linspace(0, 2 * np.pi, 80)]
    for _ in range(5):
        grid.mark_obstacles(np.array(ring))
    with pytest.raises(PlanError, match="no collision-free path"):
        plan_on_grid(grid, (0.0, 0.0, 0.0), (1.5, 0.0), 0.2, 0.1, False, 0.25, 90.0, True, 400)


def test_grid_message_encodes_free_occupied_unknown():
    grid = wall_grid()
    msg = grid_to_msg(grid, None)
    data = np.array(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width)
    r, c = grid.world_to_cell(1.0, 0.0)
    assert data[r, c] == 100
    r, c = grid.world_to_cell(-1.0, 0.0)
    assert data[r, c] == 0
    r, c = grid.world_to_cell(4.5, 4.5)
    assert data[r, c] == -1
    assert msg.info.resolution == pytest.approx(grid.resolution)


@pytest.mark.parametrize("action", ["MoveAhead", "MoveLeft", "MoveRight", "RotateLeft",
                                    "RotateRight"])
def test_pose_goal_executes_one_discrete_action(action):
    from dgn_ros.core.actions import apply_action
    from dgn_ros.nodes.planner_node import PoseGoal

    start = (1.0, 2.0, 0.3)
    target = apply_action(start, action, 0.25, 90.0)
    goal = PoseGoal(PurePursuit(max_linear=0.3, max_angular=1.0, lookahead=0.2,
                                goal_tolerance=0.05), math.radians(3.0))
    goal.set_target(start, target)
    x, y, yaw = start
    for _ in range(4000):
        v, w, done = goal.command(x, y, yaw)
        if done:
            break
        x += v * math.cos(yaw) * 0.02
        y += v * math.sin(yaw) * 0.02
        yaw += w * 0.02
    assert done and not goal.active
    assert math.hypot(x - target[0], y - target[1]) <= 0.05 + 1e-6
    err = math.atan2(math.sin(yaw - target[2]), math.cos(yaw - target[2]))
    assert abs(err) <= math.radians(3.0) + 1e-6

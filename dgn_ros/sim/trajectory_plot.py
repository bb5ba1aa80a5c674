"""Top-down trajectory pictures like the paper's Fig. 3, drawn with OpenCV.

Rooms (light floor), walls (dark lines), object footprints (grey), the target (red), the
geodesic shortest path (green), the robot's actual path (blue) with step numbers every few
steps, the start (blue disc) and the goal-image pose (green arrow). Map x goes right and map y
goes up in the picture, as on a floor plan.
"""

from __future__ import annotations

import math
import os

import cv2
import numpy as np

from dgn_ros.core.atomic_io import write_bytes_atomic

BGR = {"floor": (235, 235, 235), "wall": (40, 40, 40), "object": (170, 170, 170),
       "target": (40, 40, 220), "shortest": (60, 170, 60), "actual": (200, 90, 30),
       "start": (200, 90, 30), "goal": (40, 140, 40), "text": (60, 170, 60)}


def draw_trajectory(rooms: list, walls: list, footprints: list, target_footprint: list,
                    shortest_path: list, trajectory: list, start: list, goal_pose: list,
                    title: str = "", px_per_m: float = 40.0, margin_m: float = 0.75
                    ) -> np.ndarray:
    """A BGR uint8 image of one episode."""
    pts = np.concatenate([np.asarray(r, float).reshape(-1, 2) for r in rooms])
    lo = pts.min(axis=0) - margin_m
    hi = pts.max(axis=0) + margin_m
    w = int(math.ceil((hi[0] - lo[0]) * px_per_m))
    h = int(math.ceil((hi[1] - lo[1]) * px_per_m)) + 24
    img = np.full((h, w, 3), 255, np.uint8)

    def px(xy) -> np.ndarray:
        xy = np.asarray(xy, float).reshape(-1, 2)
        u = (xy[:, 0] - lo[0]) * px_per_m
        v = 24 + (hi[1] - xy[:, 1]) * px_per_m
        return np.round(np.stack([u, v], axis=1)).astype(np.int32)

    for room in rooms:
        cv2.fillPoly(img, [px(room)], BGR["floor"])
    for fp in footprints:
        cv2.fillPoly(img, [px(fp)], BGR["object"])
    cv2.fillPoly(img, [px(target_footprint)], BGR["target"])
    for x0, y0, x1, y1 in walls:
        a, b = px([[x0, y0], [x1, y1]])
        cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), BGR["wall"], 2)
    if len(shortest_path) > 1:
        cv2.polylines(img, [px(shortest_path)], False, BGR["shortest"], 2, cv2.LINE_AA)
    traj = [p[:2] for p in trajectory]
    if len(traj) > 1:
        cv2.polylines(img, [px(traj)], False, BGR["actual"], 2, cv2.LINE_AA)
        every = max(1, len(traj) // 8)
        for k in range(every, len(traj), every):
            u, v = px(traj[k])[0]
            cv2.putText(img, str(k), (int(u) + 3, int(v) - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                        BGR["text"], 1, cv2.LINE_AA)
    su, sv = px(start[:2])[0]
    cv2.circle(img, (int(su), int(sv)), 6, BGR["start"], -1)
    gu, gv = px(goal_pose[:2])[0]
    tip = px([[goal_pose[0] + 0.5 * math.cos(goal_pose[2]),
               goal_pose[1] + 0.5 * math.sin(goal_pose[2])]])[0]
    cv2.arrowedLine(img, (int(gu), int(gv)), (int(tip[0]), int(tip[1])), BGR["goal"], 2,
                    cv2.LINE_AA, tipLength=0.35)
    cv2.putText(img, title, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def write_png_atomic(path: str | os.PathLike, image: np.ndarray) -> None:
    """PNG-encode ``image`` and write it atomically."""
    ok, buf = cv2.imencode(".png", image)
    if not ok:  # pragma: no cover - opencv failure
        raise OSError(f"could not encode {path}")
    write_bytes_atomic(path, buf.tobytes())


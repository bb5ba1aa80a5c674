"""Synthetic ProcTHOR-format houses for the simulator tests (hand-checkable geometry)."""

from __future__ import annotations

from dgn_ros.sim.house import AssetIndex, AssetInfo

TEST_ASSETS = AssetIndex({
    "Test_Box_1": AssetInfo("Test_Box_1", "Chair", (0.5, 1.0, 0.5)),
    "Test_Box_2": AssetInfo("Test_Box_2", "Chair", (0.5, 1.0, 0.5)),
    "Test_Bar": AssetInfo("Test_Bar", "Sofa", (0.5, 0.8, 2.5)),  # 0.5 x (map) by 2.5 y (map)
})


def _pt(x, y, z):
    return {"x": x, "y": y, "z": z}


def rect_house(width: float = 4.0, depth: float = 4.0, objects: list | None = None,
               agent=(2.0, 2.0, 90.0), height: float = 2.5, doors: list | None = None) -> dict:
    """One rectangular room [0, width] × [0, depth] (map x, y), walls height ``height``.

    Unity coordinates: map x = unity x, map y = unity z. ``agent`` is (x, y, unity yaw deg).
    """
    corners = [(0.0, 0.0), (width, 0.0), (width, depth), (0.0, depth)]
    walls = []
    for k in range(4):
        (x0, y0), (x1, y1) = corners[k], corners[(k + 1) % 4]
        walls.append({"id": f"wall|1|{k}", "roomId": "room|1", "polygon": [
            _pt(x0, 0, y0), _pt(x1, 0, y1), _pt(x0, height, y0), _pt(x1, height, y1)]})
    return {
        "id": "synthetic",
        "rooms": [{"id": "room|1", "roomType": "LivingRoom",
                   "floorPolygon": [_pt(x, 0, y) for x, y in corners]}],
        "walls": walls, "doors": doors or [], "windows": [],
        "objects": objects or [],
        "metadata": {"agent": {"position": _pt(agent[0], 0.9, agent[1]),
                               "rotation": _pt(0, agent[2], 0)}, "schema": "1.0.0"},
    }


def box_object(asset: str, x: float, y: float, z: float, yaw_unity: float = 0.0,
               oid: str = "obj", children: list | None = None) -> dict:
    return {"id": oid, "assetId": asset, "position": _pt(x, z, y),
            "rotation": _pt(0, yaw_unity, 0), "children": children or []}

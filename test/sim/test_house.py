import copy
import gzip
import json
import math

import numpy as np
import pytest

from dgn_ros.paths import data_dir
from dgn_ros.sim.house import (AssetIndex, HouseError, load_houses, parse_house,
                               unity_euler_to_map_matrix, unity_yaw_to_map)
from helpers import TEST_ASSETS, box_object, rect_house


@pytest.fixture(scope="module")
def assets():
    return AssetIndex.load()


def test_real_single_room_house_parses(assets):
    (index, house), = list(load_houses(data_dir() / "houses" / "single-room.jsonl.gz", assets,
                                       indices={0}))
    assert index == 0 and not isinstance(house, HouseError)
    assert len(house.rooms) == 1 and house.walls and house.objects
    # nested children are flattened with a parent link and dense ids
    assert [o.instance_id for o in house.objects] == list(range(len(house.objects)))
    assert any(o.parent >= 0 for o in house.objects)
    fridge = next(o for o in house.objects if o.asset_id == "Fridge_25")
    # Unity (3.6255, 0.8957, 5.5668) -> map (x, z, y)
    np.testing.assert_allclose(fridge.centre, [3.6255499, 5.5668466, 0.8956716], atol=1e-6)
    assert fridge.object_type == "Fridge"
    # exterior walls are dropped; the one door is the closed front door (no hole), the
    # window holes are kept
    assert all("exterior" not in w.wall_id for w in house.walls)
    holes = [h for w in house.walls for h in w.holes]
    assert holes and not any(h.is_door for h in holes)


def _door(openness=None):
    door = {"id": "door|1|2", "wall0": "wall|1|0",
            "holePolygon": [{"x": 1.0, "y": 0.0, "z": 0}, {"x": 2.0, "y": 2.0, "z": 0}]}
    if openness is not None:
        door["openness"] = openness
    return door


@pytest.mark.parametrize("openness, holes", [(None, 1), (1, 1), (0.5, 1), (0, 0)])
def test_closed_doors_stay_wall(openness, holes):
    rec = rect_house()
    rec["doors"] = [_door(openness)]
    house = parse_house(rec, 0, TEST_ASSETS)
    cut = [h for w in house.walls for h in w.holes]
    assert len(cut) == holes
    if holes:
        assert cut[0].is_door and cut[0].start == pytest.approx(1.0) and cut[0].end == 2.0


def test_bad_door_openness_names_the_field():
    rec = rect_house()
    rec["doors"] = [_door("ajar")]
    with pytest.raises(HouseError) as info:
        parse_house(rec, 3, TEST_ASSETS)
    assert info.value.field_name == "doors[0].openness"


def test_frame_conventions():
    assert unity_yaw_to_map(0.0) == pytest.approx(math.pi / 2)  # Unity +z is map +y
    assert unity_yaw_to_map(90.0) == pytest.approx(0.0)  # Unity +x is map +x
    R = unity_euler_to_map_matrix(0, 90, 0)
    # an object's local +y (map, = Unity +z) turns to map +x under a Unity yaw of 90°
    np.testing.assert_allclose(R @ [0, 1, 0], [1, 0, 0], atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_rotated_object_size_follows_rotation():
    rec = rect_house(objects=[box_object("Test_Bar", 2.0, 2.0, 0.4, yaw_unity=90.0)])
    house = parse_house(rec, 0, TEST_ASSETS)
    fp = house.objects[0].footprint()
    extent = fp.max(axis=0) - fp.min(axis=0)
    np.testing.assert_allclose(extent, [2.5, 0.5], atol=1e-6)  # the bar now lies along x


@pytest.mark.parametrize("mutate, field", [
    (lambda r: r["objects"].append(box_object("No_Such_Asset", 1, 1, 0.5)), "objects[0].assetId"),
    (lambda r: r.update(rooms=[]), "rooms"),
    (lambda r: r["rooms"][0].update(floorPolygon=[{"x": 0, "y": 0, "z": 0}, {"x": 1, "y": 0, "z": 1},
                                                  {"x": 2, "y": 0, "z": 2}]),
     "rooms[0].floorPolygon"),
    (lambda r: r["rooms"][0].update(floorPolygon=[{"x": 0, "y": 0, "z": 0}, {"x": 4, "y": 0, "z": 4},
                                                  {"x": 4, "y": 0, "z": 0}, {"x": 0, "y": 0, "z": 4}]),
     "rooms[0].floorPolygon"),
    (lambda r: r["objects"].append({"id": "x", "assetId": "Test_Box_1",
                                    "position": {"x": "a", "y": 0, "z": 0}}),
     "objects[0].position.x"),
    (lambda r: r["walls"][0].update(polygon=r["walls"][0]["polygon"][:2]), "walls[0].polygon"),
    (lambda r: r.update(doors=[{"id": "d", "wall0": "nope", "holePolygon": []}]), "doors[0].wall0"),
])
def test_bad_input_names_house_and_field(mutate, field):
    rec = rect_house()
    mutate(rec)
    with pytest.raises(HouseError) as info:
        parse_house(rec, 7, TEST_ASSETS)
    assert info.value.house_index == 7
    assert info.value.field_name == field
    assert "house 7" in str(info.value) and field in str(info.value)


def test_load_houses_reports_bad_lines_and_goes_on(tmp_path):
    good = rect_house()
    bad = copy.deepcopy(good)
    bad["objects"] = [box_object("Unknown_9", 1, 1, 0.5)]
    path = tmp_path / "h.jsonl.gz"
    with gzip.open(path, "wt") as f:
        f.write(json.dumps(good) + "\n" + json.dumps(bad) + "\n{not json\n" + json.dumps(good) + "\n")
    out = list(load_houses(path, TEST_ASSETS))
    assert [i for i, _ in out] == [0, 1, 2, 3]
    assert isinstance(out[1][1], HouseError) and "Unknown_9" in str(out[1][1])
    assert isinstance(out[2][1], HouseError) and out[2][1].house_index == 2
    assert not isinstance(out[0][1], HouseError) and not isinstance(out[3][1], HouseError)


def test_missing_houses_file_is_clear(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        list(load_houses(tmp_path / "none.jsonl.gz", TEST_ASSETS))


def test_point_in_edges_agrees_with_points_in_polygon():
    """The simulator's floor test for one point gives the vectorised test's answer, on and
    off the polygons' edges and corners (grid-aligned, like ProcTHOR rooms)."""
    import numpy as np
    from dgn_ros.sim.geometry import point_in_edges, points_in_polygon, polygon_edges

    rng = np.random.default_rng(0)
    for _ in range(100):
        n = int(rng.integers(3, 12))
        ang, r = np.sort(rng.uniform(0, 2 * np.pi, n)), rng.uniform(1, 5, n)
        poly = np.round(np.stack([r * np.cos(ang), r * np.sin(ang)], 1) * 4) / 4
        pts = np.round(rng.uniform(-6, 6, (200, 2)) * 8) / 8
        edges = polygon_edges(poly)
        got = [point_in_edges(float(x), float(y), edges) for x, y in pts]
        assert got == points_in_polygon(pts, poly).tolist()

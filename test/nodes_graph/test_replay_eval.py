"""dgn-replay-eval: a sim recording replayed through perception + IKG, scored against the
ground truth recorded in the same bag."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dgn_ros.tools import replay_eval
from sim_bag import write_sim_bag


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    from dgn_interfaces.msg import IkgNode, IkgSnapshot
    from geometry_msgs.msg import Point

    # A "recorded live IKG": the true chair1 centre and a bed that the scene does not hold.
    snap = IkgSnapshot(revision=7, nodes=[
        IkgNode(id=0, category="Chair", position=Point(x=4.5, y=1.2, z=0.45)),
        IkgNode(id=1, category="Bed", position=Point(x=3.0, y=3.0, z=0.3))])
    path = tmp_path_factory.mktemp("replay") / "sim_run"
    meta = write_sim_bag(path, snapshot=snap)
    return path, meta


def test_replay_eval_reports_recall_and_precision(sim_bag, tmp_path, capsys):
    path, meta = sim_bag
    # the bag's odometry + the default extrinsics reproduce the simulator's camera pose
    assert max(meta["camera_errors"]) < 1e-6
    out = tmp_path / "report.json"
    assert replay_eval.main([str(path), "--keypoints", "orb", "--position-tolerance-m", "0.5",
                             "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "recall" in table and "replay-test/0" in table and "total" in table
    report = json.loads(out.read_text())
    assert report["pose_source"] == "odom"  # auto: this bag has no /tf
    tot = report["total"]
    assert tot["frames"] == meta["frames"]
    # All four objects come into view during the two turns on the spot.
    assert tot["visible_instances"] == 4, tot
    assert tot["recall"] == 1.0, tot
    # Every node is accounted for; the 2 m sofa seen end-on from two places may split once.
    assert tot["true_positives"] == 4 and tot["wrong_category"] == tot["unassigned"] == 0, tot
    assert tot["ikg_nodes"] == 4 + tot["duplicates"] and tot["duplicates"] <= 1, tot
    assert tot["precision"] == pytest.approx(4 / tot["ikg_nodes"])
    # and each IKG node sits at its object (centre of the visible surface: within 0.6 m)
    for node in tot["nodes"]:
        cat, centre = meta["instances"][node["gt"]]
        assert cat == node["category"]
        assert np.linalg.norm(np.array(node["position"][:2]) - centre[:2]) < 0.6, node
    assert tot["recorded_nodes"] == 2 and tot["recorded_reproduced"] == 1, tot
    assert "1/2" in table


def test_replay_eval_refuses_a_bag_without_ground_truth(tmp_path, capsys):
    from dgn_ros.tools.bag_io import BagWriter

    w = BagWriter(tmp_path / "nogt")
    w.add_topic("/camera/camera/color/image_raw", "sensor_msgs/msg/Image")
    w.close()
    assert replay_eval.main([str(tmp_path / "nogt")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dgn-replay-eval: error: bag ") and "/sim/instance_ids" in err, err
    assert replay_eval.main([str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_each_episode_starts_a_new_ikg(tmp_path, capsys):
    meta = write_sim_bag(tmp_path / "two", episodes=2)
    out = tmp_path / "two.json"
    assert replay_eval.main([str(tmp_path / "two"), "--keypoints", "orb", "--out",
                             str(out)]) == 0
    report = json.loads(out.read_text())
    first, second = report["episodes"]
    assert (first["episode"], second["episode"]) == ("replay-test/0", "replay-test/1")
    # the same path in the same house, from an empty graph each time: the same scores
    for key in ("frames", "visible_instances", "ikg_nodes", "true_positives", "recall"):
        assert first[key] == second[key], (key, first, second)
    assert report["total"]["frames"] == meta["frames"] == 2 * first["frames"]
    assert report["total"]["visible_instances"] == 8

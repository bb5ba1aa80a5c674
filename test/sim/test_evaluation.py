import gzip
import json

import cv2
import numpy as np
import pytest

from dgn_ros.paths import data_dir
from dgn_ros.sim import compare, eval_cli
from dgn_ros.sim.config import SimulatorConfig, config_from_dict
from dgn_ros.sim.evaluation import HouseJob, run_house, spl, summarise
from dgn_ros.sim.perception import GroundTruthPerception, NoisyPerception, to_observations
from dgn_ros.sim.config import PerceptionConfig
from dgn_ros.sim.house import parse_house
from dgn_ros.sim.simulator import HouseSimulator
from helpers import TEST_ASSETS, box_object, rect_house

CFG = config_from_dict({"simulator": {"width": 64, "height": 48},
                        "episodes": {"episodes_per_house": 2, "min_goal_pixels": 10}})


def test_spl_formula():
    assert spl(True, 2.0, 2.0) == 1.0
    assert spl(True, 2.0, 4.0) == 0.5
    assert spl(False, 2.0, 2.0) == 0.0
    assert spl(True, 2.0, 1.0) == 1.0  # never above 1


def test_oracle_spl_is_one_and_random_is_reproducible():
    houses = str(data_dir() / "houses" / "dev.jsonl.gz")
    out = run_house(HouseJob(houses, 2, ["oracle", "random"], CFG, count=2))
    assert not out.skipped and len(out.episodes) == 2
    oracle = [r for r in out.results if r.agent == "oracle"]
    assert all(r.success for r in oracle)
    assert all(r.spl == pytest.approx(1.0) for r in oracle)
    assert all(r.path_length == pytest.approx(r.shortest_path_length) for r in oracle)
    again = run_house(HouseJob(houses, 2, ["random"], CFG, episodes=out.episodes))
    first = [r.actions for r in out.results if r.agent == "random"]
    assert [r.actions for r in again.results] == first
    (s_or, s_rand) = sorted(summarise(out.results), key=lambda s: s.agent)
    assert s_or.success_rate == 100.0 and s_or.spl == pytest.approx(100.0)


def test_ground_truth_and_noisy_perception():
    rec = rect_house(objects=[box_object("Test_Box_1", 3.0, 2.0, 0.5)])
    with HouseSimulator(parse_house(rec, 0, TEST_ASSETS), SimulatorConfig(width=64, height=48)) \
            as sim:
        sim.set_pose(2.0, 2.0, 0.0)
        frame = sim.render()
        dets = GroundTruthPerception(sim.instances).detect(frame)
        assert [d.category for d in dets] == ["Chair"] and dets[0].instance_hint == 0
        obs = to_observations(frame, dets)
        # visible front face at x = 2.75; the median point lies on it, centred in y
        assert obs[0].position[0] == pytest.approx(2.75, abs=0.02)
        assert obs[0].position[1] == pytest.approx(2.0, abs=0.05)
        # the floor points of the mask, one per cell, lie under the box (x 2.75-3.25, y 1.75-2.25)
        fp = obs[0].footprint
        assert fp.shape[1] == 2 and len(fp) >= 3
        assert fp[:, 0].min() == pytest.approx(2.75, abs=0.01)
        assert (fp[:, 0] <= 3.25 + 1e-3).all() and (np.abs(fp[:, 1] - 2.0) <= 0.25 + 1e-3).all()
        assert NoisyPerception(sim.instances, PerceptionConfig(miss_rate=1.0)).detect(frame) == []
        noisy = NoisyPerception(sim.instances, PerceptionConfig(false_positive_rate=5.0), seed=1)
        fps = [d for _ in range(5) for d in noisy.detect(frame) if d.instance_hint == -1]
        assert fps and all(d.score < 1 for d in fps)


def test_cli_writes_table_pictures_and_counts_bad_house(tmp_path, capsys):
    src = data_dir() / "houses" / "single-room.jsonl.gz"
    with gzip.open(src, "rt") as f:
        lines = [next(f) for _ in range(2)]
    bad = json.loads(lines[1])
    bad["objects"][0]["assetId"] = "Nope_1"
    houses = tmp_path / "h.jsonl.gz"
    with gzip.open(houses, "wt") as f:
        f.write(lines[0] + json.dumps(bad) + "\n")
    cfg = tmp_path / "sim.yaml"
    cfg.write_text("simulator: {width: 64, height: 48}\n"
                   "episodes: {episodes_per_house: 2, min_goal_pixels: 10}\n")
    out = tmp_path / "out"
    code = eval_cli.main(["--houses", str(houses), "--config", str(cfg), "--agents",
                          "oracle,random", "--workers", "1", "--out", str(out), "--no-progress"])
    assert code == 0
    table = (out / "results.md").read_text()
    assert "| oracle | 100.0 | 100.0 | 0.0 / 0.0 |" in table
    assert "skipped houses: 1" in table and "house 1" in table and "Nope_1" in table
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["skipped"]) == 1 and summary["episodes"] >= 1
    pngs = sorted((out / "trajectories").glob("*.png"))
    assert pngs and cv2.imread(str(pngs[0])) is not None
    per_ep = sorted((out / "results" / "oracle").glob("*.json"))
    assert len(per_ep) == summary["episodes"]
    assert {"success_rate_ci95", "spl_ci95"} <= set(summary["summaries"][0])
    # the results by target category, below the main table and in the summary
    assert "## By target category" in table and "### random" in table
    walk = summary["by_category"]["random"]
    assert sum(row["episodes"] for row in walk) == summary["episodes"]
    random_spl = [s for s in summary["summaries"] if s["agent"] == "random"][0]["spl"]
    assert sum(row["spl_lost_share"] for row in walk) == pytest.approx(100.0 - random_spl)
    # neither agent names what its moves are for: no table of where the successes drove
    assert "## Where the successes drove" not in table and summary["driving"] == []
    # the two agents of one run, compared episode by episode: the oracle wins every episode
    # the random walk failed
    assert compare.main([str(out), str(out), "--agent", "random", "--agent-b", "oracle"]) == 0
    printed = capsys.readouterr().out
    random_failed = sum(not json.loads(p.read_text())["success"]
                        for p in (out / "results" / "random").glob("*.json"))
    assert random_failed >= 1
    assert f"paired episodes: {summary['episodes']}" in printed
    assert f"won by B ({random_failed})" in printed and "lost by B (0)" in printed
    # rerunning the saved episodes reproduces the numbers
    out2 = tmp_path / "out2"
    assert eval_cli.main(["--houses", str(houses), "--config", str(cfg), "--agents", "random",
                          "--episodes-file", str(out / "episodes.json"), "--out", str(out2),
                          "--no-progress"]) == 0
    a = json.loads((out / "summary.json").read_text())["summaries"]
    b = json.loads((out2 / "summary.json").read_text())["summaries"]
    assert [s for s in a if s["agent"] == "random"][0]["spl"] == b[0]["spl"]
    # ... and in other houses they are refused, not run at whatever stands there
    other = tmp_path / "other.jsonl.gz"
    other.write_bytes(houses.read_bytes())
    code = eval_cli.main(["--houses", str(other), "--config", str(cfg), "--agents", "random",
                          "--episodes-file", str(out / "episodes.json"), "--out",
                          str(tmp_path / "out3"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "drawn in h.jsonl.gz" in err and "other.jsonl.gz" in err


def test_cli_rejects_unknown_agent(tmp_path, capsys):
    code = eval_cli.main(["--agents", "nope", "--out", str(tmp_path), "--no-progress"])
    assert code == 2 and "unknown agent 'nope'" in capsys.readouterr().err


def test_dgn_agents_run_on_the_core_navigator():
    from dgn_ros.sim.agents import AGENTS, register_dgn_agents
    from dgn_ros.sim.simulator import ACTIONS

    assert set(register_dgn_agents()) == {"dgn", "dgn-no-ekg", "dgn-no-ikg",
                                        "dgn-no-prompts"}
    assert "dgn" in AGENTS
    houses = str(data_dir() / "houses" / "single-room.jsonl.gz")
    cfg = config_from_dict({"simulator": {"width": 64, "height": 48},
                            "episodes": {"episodes_per_house": 1, "min_goal_pixels": 10,
                                         "max_steps": 60}})
    out = run_house(HouseJob(houses, 0, ["dgn"], cfg, count=1))
    assert not out.skipped and len(out.results) == 1
    r = out.results[0]
    assert not r.error and set(r.actions) <= set(ACTIONS) and 0 < len(r.actions) <= 60
    assert 0.0 <= r.spl <= 1.0 and r.decision_ms_mean > 0.0
    # the metres driven under each of the navigator's activities add up to the path
    assert set(r.driven_m) <= {"goal", "prompt", "explore", "other"}
    assert sum(r.driven_m.values()) == pytest.approx(r.path_length)


def test_goal_image_with_nothing_recognised_fails_without_ground_truth():
    # the perception reports nothing below 10^6 pixels, so the goal image shows no object: the
    # agent must not fall back to the episode's true category; it ends at once, unsuccessful
    from dgn_ros.sim.agents import register_dgn_agents

    register_dgn_agents()
    houses = str(data_dir() / "houses" / "single-room.jsonl.gz")
    base = {"simulator": {"width": 64, "height": 48},
            "episodes": {"episodes_per_house": 1, "min_goal_pixels": 10, "max_steps": 60}}
    episodes = run_house(HouseJob(houses, 0, [], config_from_dict(base), count=1)).episodes
    blind = config_from_dict({**base, "perception": {"min_pixels": 1_000_000}})
    out = run_house(HouseJob(houses, 0, ["dgn"], blind, episodes=episodes))
    r, = out.results
    assert not r.success and r.actions == ["Done"] and r.goal_category == ""
    assert r.error == "goal image: the perception recognised no object in it"
    s, = summarise(out.results)
    assert s.goal_recognised == 0.0 and s.success_rate == 0.0
    seen = run_house(HouseJob(houses, 0, ["dgn"], config_from_dict(base), episodes=episodes))
    assert summarise(seen.results)[0].goal_recognised == 100.0


def test_cli_dgn_config_is_checked_and_recorded(tmp_path, capsys):
    code = eval_cli.main(["--agents", "dgn", "--dgn-config", str(tmp_path / "none.yaml"),
                          "--out", str(tmp_path), "--no-progress"])
    assert code == 2 and "evaluation.dgn_config" in capsys.readouterr().err
    # a DGN config of its own: the run records it (resolved) and its digest
    dgn = tmp_path / "dgn.yaml"
    dgn.write_text("navigator: {scan_at_start: false}\n")
    cfg = tmp_path / "sim.yaml"
    cfg.write_text("simulator: {width: 64, height: 48}\n"
                   "episodes: {episodes_per_house: 1, min_goal_pixels: 10, max_steps: 20}\n")
    houses = str(data_dir() / "houses" / "single-room.jsonl.gz")
    out = tmp_path / "out"
    assert eval_cli.main(["--houses", houses, "--max-houses", "1", "--config", str(cfg),
                          "--agents", "dgn", "--dgn-config", str(dgn), "--workers", "1",
                          "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dgn_config"]["navigator"]["scan_at_start"] is False
    assert "+dgn:" in summary["config_digest"]


def test_cli_first_house_draws_from_the_houses_after_it(tmp_path, capsys):
    """--first-house: a second tuning set from the houses a first one did not use (each
    house's episodes are drawn from its own random stream, so they do not depend on it)."""
    import argparse

    from dgn_ros.sim.config import load_config as load_sim_config

    houses = str(data_dir() / "houses" / "dev.jsonl.gz")
    cfg = load_sim_config()

    def jobs(**kw):
        args = argparse.Namespace(episodes_file=None, houses=houses, max_houses=None,
                                  episodes=None, first_house=0)
        vars(args).update(kw)
        return [j.house_index for j in eval_cli._jobs(args, cfg)[0]]

    assert jobs(first_house=60) == list(range(60, 140))
    assert jobs(first_house=60, max_houses=3) == [60, 61, 62]
    per = cfg.episodes.episodes_per_house
    assert jobs(first_house=60, episodes=2 * per + 1) == [60, 61, 62]
    assert jobs()[:2] == [0, 1]
    code = eval_cli.main(["--houses", houses, "--first-house", "140", "--out",
                          str(tmp_path), "--no-progress"])
    assert code == 2 and "--first-house: 140" in capsys.readouterr().err


def test_the_goal_depth_switch_picks_the_remote_on_the_table():
    """evaluation.goal_depth: dev house 11's first episode of seed 1 (dev-11-0) asks for a
    remote control lying on a dining table, both straddling the goal image's centre. From the
    RGB image alone the table is the goal (the robot said Done at its middle, 1.81 m from the
    remote); with the goal image's depth the remote is, unless the depth rule is switched off
    (``perception.goal_max_depth_m: 0``)."""
    from dgn_ros.sim.agents import register_dgn_agents

    register_dgn_agents()
    houses = str(data_dir() / "houses" / "dev.jsonl.gz")
    base = {"episodes": {"seed": 1, "episodes_per_house": 2, "max_steps": 1}}
    episodes = run_house(HouseJob(houses, 11, [], config_from_dict(base))).episodes
    assert episodes[0].episode_id == "dev-11-0" and episodes[0].target_category == "RemoteControl"
    for depth, max_depth, category in ((True, 1.5, "RemoteControl"), (False, 1.5, "DiningTable"),
                                       (True, 0.0, "DiningTable")):
        cfg = config_from_dict({**base, "evaluation": {"goal_depth": depth},
                                "perception": {"goal_max_depth_m": max_depth}})
        r = run_house(HouseJob(houses, 11, ["dgn"], cfg, episodes=episodes[:1])).results[0]
        assert r.goal_category == category, (depth, max_depth, r.goal_category)


def _two_house_run(tmp_path):
    """Two single-room houses at 64x48: (houses file, sim config, base argv)."""
    src = data_dir() / "houses" / "single-room.jsonl.gz"
    with gzip.open(src, "rt") as f:
        lines = [next(f) for _ in range(2)]
    houses = tmp_path / "h.jsonl.gz"
    with gzip.open(houses, "wt") as f:
        f.write("".join(lines))
    cfg = tmp_path / "sim.yaml"
    cfg.write_text("simulator: {width: 64, height: 48}\n"
                   "episodes: {episodes_per_house: 2, min_goal_pixels: 10}\n")
    return ["--houses", str(houses), "--config", str(cfg), "--agents", "oracle,random",
            "--workers", "1", "--no-progress", "--pictures", "0"]


def test_an_interrupted_run_keeps_its_finished_houses_and_resumes(tmp_path, monkeypatch,
                                                                     capsys):
    argv = _two_house_run(tmp_path)
    full = tmp_path / "full"
    assert eval_cli.main(argv + ["--out", str(full)]) == 0
    assert sorted(p.name for p in (full / "houses").iterdir()) == \
        ["house-0.json", "house-1.json", "run.json"]

    # Ctrl-C while the second house runs: the first is saved, the outputs cover it
    real = eval_cli.run_house
    calls = []

    def interrupted_second(job):
        calls.append(job.house_index)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(job)

    part = tmp_path / "part"
    monkeypatch.setattr(eval_cli, "run_house", interrupted_second)
    assert eval_cli.main(argv + ["--out", str(part)]) == 130
    err = capsys.readouterr().err
    assert "interrupted: 1 of 2 houses done" in err and "--resume" in err
    assert (part / "houses" / "house-0.json").is_file()
    assert not (part / "houses" / "house-1.json").exists()
    partial = json.loads((part / "summary.json").read_text())
    assert partial["episodes"] == 2

    # --resume runs only the missing house, and the numbers are those of the whole run
    calls.clear()
    monkeypatch.setattr(eval_cli, "run_house", lambda job: calls.append(job.house_index)
                        or real(job))
    assert eval_cli.main(argv + ["--out", str(part), "--resume"]) == 0
    assert calls == [1]
    assert "resuming: 1 of 2 houses already done" in capsys.readouterr().err
    a = json.loads((full / "summary.json").read_text())
    b = json.loads((part / "summary.json").read_text())

    def numbers(summary):   # decision times differ between runs
        return [{k: v for k, v in s.items() if k != "decision_ms"} for s in summary["summaries"]]

    assert numbers(a) == numbers(b) and b["episodes"] == a["episodes"] == 4
    assert b["agent_episodes_run"] == a["agent_episodes_run"] // 2 == 4
    assert sorted(p.name for p in (part / "results" / "random").glob("*.json")) == \
        sorted(p.name for p in (full / "results" / "random").glob("*.json"))

    # a saved house that cannot be read runs again; a fresh run clears the saved houses
    (part / "houses" / "house-0.json").write_text("{ truncated")
    calls.clear()
    assert eval_cli.main(argv + ["--out", str(part), "--resume"]) == 0
    assert calls == [0] and "house-0.json is unreadable" in capsys.readouterr().err
    calls.clear()
    assert eval_cli.main(argv + ["--out", str(part)]) == 0
    assert calls == [0, 1]


def test_resume_refuses_another_run_or_none(tmp_path, capsys):
    argv = _two_house_run(tmp_path)
    out = tmp_path / "out"
    code = eval_cli.main(argv + ["--out", str(out), "--resume"])
    assert code == 2 and "holds no run to resume" in capsys.readouterr().err
    assert eval_cli.main(argv + ["--out", str(out), "--episodes", "2"]) == 0
    capsys.readouterr()
    # other agents, another episode count, another config: refused, naming what differs
    i = argv.index("--agents")
    other = argv[:i + 1] + ["random"] + argv[i + 2:]
    assert eval_cli.main(other + ["--out", str(out), "--episodes", "2", "--resume"]) == 2
    assert "other agents" in capsys.readouterr().err
    assert eval_cli.main(argv + ["--out", str(out), "--episodes", "4", "--resume"]) == 2
    assert "other houses or episodes" in capsys.readouterr().err
    assert eval_cli.main(argv + ["--out", str(out), "--episodes", "2", "--seed", "5",
                                 "--resume"]) == 2
    assert "other configuration" in capsys.readouterr().err
    # the worker count does not change a result: resuming with another one is fine
    j = argv.index("--workers")
    more = argv[:j + 1] + ["2"] + argv[j + 2:]
    assert eval_cli.main(more + ["--out", str(out), "--episodes", "2", "--resume"]) == 0


def test_ground_truth_detections_match_their_masks():
    """Detections come from one sort of the instance image: each one's box, pixel index and
    centre must be those its own mask gives (the old scan of the image per instance)."""
    import numpy as np
    from dgn_ros.paths import data_dir as _data_dir
    from dgn_ros.sim.house import AssetIndex, load_houses
    from dgn_ros.sim.perception import _bbox, backproject

    (_, house), = list(load_houses(_data_dir() / "houses" / "single-room.jsonl.gz",
                                   AssetIndex.load(), indices={0}))
    with HouseSimulator(house, SimulatorConfig(width=96, height=72)) as sim:
        sim.reset()
        frame = sim.render()
        dets = GroundTruthPerception(sim.instances, PerceptionConfig(min_pixels=1)).detect(frame)
        assert len(dets) >= 2
        for det in dets:
            assert det.bbox == _bbox(det.mask)
            np.testing.assert_array_equal(det.pixel_index, np.flatnonzero(det.mask))
            np.testing.assert_array_equal(backproject(frame, det.mask, det.pixel_index),
                                          backproject(frame, det.mask))
        shown = {d.instance_hint for d in dets}
        assert shown == set(np.unique(frame.instance_ids[frame.instance_ids >= 0]).tolist()
                            ) & set(sim.instances)


def test_a_start_that_cannot_reach_the_goal_pose_is_named(tmp_path, capsys):
    """dev house 52's living room has no door to the kitchen. dev-D's dev-52-0, drawn before
    the start came from the goal pose's free space, put the robot in the kitchen, 2.5 m
    through the wall from the dining table the goal image was taken of inside the living
    room: the run names such an episode (it still runs), and not the redrawn one."""
    import dataclasses

    houses = str(data_dir() / "houses" / "dev.jsonl.gz")
    cfg = config_from_dict({"episodes": {"seed": 11, "episodes_per_house": 1}})
    (ep,) = run_house(HouseJob(houses, 52, [], cfg)).episodes
    assert ep.episode_id == "dev-52-0" and ep.target_category == "DiningTable"
    old = dataclasses.replace(ep, episode_id="dev-52-0-old", start=[8.5, 2.0, 0.0],
                              shortest_path_length=2.5)
    out = run_house(HouseJob(houses, 52, ["oracle"], cfg, episodes=[ep, old]))
    assert out.unreachable_goals == ["dev-52-0-old"]
    assert [r.success for r in out.results] == [True, True]   # within 1 m, through the wall
    # dgn-eval warns and lists them in summary.json
    from dgn_ros.sim.episodes import save_episodes

    save_episodes(tmp_path / "e.json", [ep, old], {"seed": 11})
    code = eval_cli.main(["--houses", houses, "--episodes-file", str(tmp_path / "e.json"),
                          "--agents", "oracle", "--workers", "1", "--out",
                          str(tmp_path / "out"), "--no-progress"])
    assert code == 0
    assert "start cannot reach the goal image's pose" in capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["unreachable_goals"] == ["dev-52-0-old"] and summary["episodes"] == 2

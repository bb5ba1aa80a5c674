"""dgn-eval-compare: paired differences of two runs of the same episodes."""
import json
import math

import pytest

from dgn_ros.sim import compare as cmp


def _write_run(folder, agent, rows):
    d = folder / "results" / agent
    d.mkdir(parents=True)
    for eid, success, spl, steps, actions in rows:
        (d / f"{eid}.json").write_text(json.dumps({
            "episode_id": eid, "agent": agent, "success": success, "spl": spl, "steps": steps,
            "shortest_path_length": 2.0, "actions": actions, "decision_ms_mean": 5.0}))
    return folder


def test_ci95_half_width():
    assert cmp.ci95_half_width([]) == 0.0
    assert cmp.ci95_half_width([1.0]) == 0.0
    # sd of (0, 1) is 1/sqrt(2); the mean's standard error is 1/2
    assert cmp.ci95_half_width([0.0, 1.0]) == pytest.approx(cmp.Z95 * 0.5)
    assert cmp.ci95_half_width([3.0, 3.0, 3.0]) == 0.0


def test_paired_difference_counts_and_interval():
    a = {f"e{i}": {"success": i % 2 == 0, "spl": 0.5 if i % 2 == 0 else 0.0, "steps": 100,
                   "shortest": 2.0, "actions": ["MoveAhead"], "decision_ms": 4.0}
         for i in range(20)}
    b = {k: dict(v) for k, v in a.items()}
    b["e1"].update(success=True, spl=0.8, actions=["MoveLeft"])      # won
    b["e2"].update(success=False, spl=0.0, actions=["MoveLeft"])     # lost
    b["e4"].update(spl=0.6, actions=["MoveLeft"])                     # another route, higher
    b["e6"].update(spl=0.4, actions=["MoveRight"])                    # another route, lower
    b["e8"].update(actions=["RotateLeft"])                            # another route, same SPL
    b["x"] = dict(b["e0"])                                            # only in B
    c = cmp.compare(a, b)
    assert c.episodes == 20 and c.only_a == 0 and c.only_b == 1
    assert c.won == ["e1"] and c.lost == ["e2"]
    assert sorted(c.other_routes) == ["e4", "e6", "e8"]
    assert (c.spl_higher, c.spl_lower) == (1, 1)
    assert c.sr_diff == pytest.approx(0.0)
    assert c.spl_diff == pytest.approx(100.0 * (0.8 - 0.5 + 0.1 - 0.1) / 20)
    assert c.a.sr == pytest.approx(50.0) and c.a.sr_ci95 > 20.0
    assert c.spl_diff_ci95 > 0
    text = cmp.format_comparison(c, "base", "change", a, b)
    assert "paired episodes: 20 (left out: 0 only in A, 1 only in B)" in text
    assert "won by B (1): e1" in text and "lost by B (1): e2" in text
    assert "other routes: 3 (SPL higher in 1, lower in 1)" in text
    assert "e1: F 0.000 100 -> S 0.800 100" in text


def test_pairing_narrows_the_interval_of_a_small_change():
    # most of a run's spread is which episodes are hard; a change that moves every SPL a
    # little is measured far more tightly on the paired differences than by two SPLs
    base = [0.0, 0.2, 0.9, 0.5, 1.0, 0.0, 0.7, 0.3, 0.6, 0.1] * 4
    a = {f"e{i}": {"success": v > 0, "spl": v, "steps": 50, "shortest": 2.0,
                   "actions": [str(i)], "decision_ms": 1.0} for i, v in enumerate(base)}
    b = {k: dict(v, spl=min(1.0, v["spl"] + (0.02 if v["success"] else 0.0)),
                 actions=v["actions"] + ["x"]) for k, v in a.items()}
    c = cmp.compare(a, b)
    assert c.won == [] and c.lost == [] and len(c.other_routes) == 40
    assert 0.0 < c.spl_diff < 2.0
    assert c.spl_diff_ci95 < c.a.spl_ci95 / 10


def test_decision_time_is_per_step_over_all_episodes():
    # as dgn-eval's table: an episode of three actions weighs three times one of one
    a = {"e0": {"success": True, "spl": 1.0, "steps": 1, "shortest": 2.0,
                "actions": ["Done"], "decision_ms": 1.0},
         "e1": {"success": True, "spl": 1.0, "steps": 3, "shortest": 2.0,
                "actions": ["MoveAhead", "MoveAhead", "Done"], "decision_ms": 4.0}}
    c = cmp.compare(a, a)
    assert c.a.decision_ms == pytest.approx((1.0 * 1 + 4.0 * 3) / 4)
    assert c.a.mean_steps == pytest.approx(2.0)


def test_other_episodes_under_one_id_are_refused():
    a = {"e0": {"success": True, "spl": 1.0, "steps": 9, "shortest": 2.0, "actions": [],
                "decision_ms": 1.0}}
    b = {"e0": dict(a["e0"], shortest=3.5)}
    with pytest.raises(cmp.CompareError, match="episode e0: shortest path 2.00 m in A, 3.50"):
        cmp.compare(a, b)
    with pytest.raises(cmp.CompareError, match="share no episode"):
        cmp.compare(a, {"e1": a["e0"]})


def test_cli_compares_two_agents_and_names_bad_input(tmp_path, capsys):
    run = tmp_path / "run"
    _write_run(run, "dgn-no-ekg", [("e0", False, 0.0, 500, ["MoveAhead"]),
                                   ("e1", True, 0.5, 40, ["MoveAhead"])])
    _write_run(run, "dgn", [("e0", True, 0.9, 30, ["MoveLeft"]),
                            ("e1", True, 0.5, 40, ["MoveAhead"])])
    assert cmp.main([str(run), str(run), "--agent", "dgn-no-ekg", "--agent-b", "dgn", "-v"]) == 0
    out = capsys.readouterr().out
    assert "won by B (1): e0" in out and "e0: F 0.000 500 -> S 0.900 30" in out
    assert "B - A +50.0" in out
    # a folder without the agent names what it has
    assert cmp.main([str(run), str(run), "--agent", "oracle"]) == 2
    err = capsys.readouterr().err
    assert "no results of agent 'oracle'" in err and "dgn, dgn-no-ekg" in err
    assert cmp.main([str(tmp_path / "nothing"), str(run)]) == 2
    assert "not a dgn-eval output folder" in capsys.readouterr().err
    # a corrupt result file is named, not a traceback
    (run / "results" / "dgn" / "e1.json").write_text("{\"episode_id\": ")
    assert cmp.main([str(run), str(run)]) == 2
    err = capsys.readouterr().err
    assert "e1.json: not a dgn-eval episode result" in err
    assert math.isfinite(cmp.Z95)

"""dgn_ros.sim.breakdown: results by target category and how the failures end."""

import pytest

from dgn_ros.sim.breakdown import (breakdown_markdown, category_breakdown, driving_breakdown,
                                   driving_markdown, failure_kind)
from dgn_ros.sim.evaluation import EpisodeResult


def result(eid, category, success, spl, done=True, error="", shortest=4.0, agent="dgn"):
    return EpisodeResult(eid, agent, 0, category, success, spl, 10, 5.0, shortest, done,
                         0.5 if success else 2.0, 1.0, 2.0, 0, error=error)


def test_failure_kinds():
    assert failure_kind(result("a", "Chair", True, 0.8)) is None
    assert failure_kind(result("b", "Chair", False, 0.0)) == "wrong done"
    assert failure_kind(result("c", "Chair", False, 0.0, done=False)) == "out of steps"
    assert failure_kind(result("d", "Chair", False, 0.0, done=False,
                               error="house 3: start in collision")) == "error"


def test_rows_by_hand_and_the_shares_add_up():
    rs = [result("1", "Chair", True, 0.5, shortest=2.0),
          result("2", "Chair", False, 0.0, shortest=6.0),
          result("3", "Bed", True, 0.9),
          result("4", "Bed", False, 0.0, done=False),
          result("5", "Sink", False, 0.0, done=False, error="goal image: nothing recognised"),
          result("6", "Sink", True, 1.0, agent="oracle")]
    out = category_breakdown(rs)
    assert list(out) == ["dgn", "oracle"]
    chair, bed, sink = out["dgn"]            # the costliest first: 1.5, 1.1 and 1.0 of 5
    assert (chair.category, bed.category, sink.category) == ("Chair", "Bed", "Sink")
    assert chair.episodes == 2 and chair.success_rate == 50.0 and chair.spl == 25.0
    assert (chair.wrong_done, chair.out_of_steps, chair.errors) == (1, 0, 0)
    assert chair.mean_shortest_m == 4.0
    assert chair.spl_lost_share == pytest.approx(100 * 1.5 / 5)
    assert (bed.wrong_done, bed.out_of_steps) == (0, 1) and sink.errors == 1
    dgn_spl = 100 * sum(r.spl for r in rs[:5]) / 5
    assert sum(r.spl_lost_share for r in out["dgn"]) == pytest.approx(100 - dgn_spl)
    assert out["oracle"][0].spl_lost_share == 0.0
    md = breakdown_markdown(out)
    assert "### dgn" in md and "### oracle" in md
    assert "| Chair | 2 | 50.0 | 25.0 | 1 | 0 | 0 | 4.0 | 30.0 |" in md
    assert md.index("| Chair |") < md.index("| Bed |") < md.index("| Sink |")


def test_where_the_successes_drove_by_hand():
    """The driving table sums the successes' metres under each activity (a failure's are
    left out) and lists no agent that names none (the oracle's results carry no driven_m)."""
    a = result("1", "Chair", True, 0.5)
    a.driven_m = {"explore": 3.0, "goal": 2.0}
    b = result("2", "Bed", True, 0.8)
    b.driven_m = {"goal": 1.5, "prompt": 0.5, "other": 0.3}
    c = result("3", "Bed", False, 0.0)
    c.driven_m = {"explore": 40.0}
    rows = driving_breakdown([a, b, c, result("4", "Sink", True, 1.0, agent="oracle")])
    assert [r.agent for r in rows] == ["dgn"]
    (row,) = rows
    assert row.successes == 2 and row.shortest_m == 8.0 and row.driven_m == 10.0
    assert row.by_activity == {"explore": 3.0, "goal": 3.5, "prompt": 0.5, "other": 0.3}
    md = driving_markdown(rows)
    assert "| Agent | Successes | Shortest paths (m) | Driven (m) | goal (m) | prompt (m) | " \
           "explore (m) | other (m) |" in md
    assert "| dgn | 2 | 8.0 | 10.0 | 3.5 | 0.5 | 3.0 | 0.3 |" in md
    assert driving_markdown(driving_breakdown([result("5", "Sink", True, 1.0)])) == ""

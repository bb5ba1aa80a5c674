"""Where an agent's SR and SPL go: its results by target category, and how its failures end.

One SPL number hides which goals cost it. On dev-D (409 episodes) the chairs were 53 of the
episodes and 7.6 of the 46.5 SPL points lost, 18 of their 19 failures a Done 1.05 to 2.7 m
from the goal chair; the house plants lost 3.5 points with one failure, the rest in the
successes' driving: two different problems behind one number. ``dgn-eval`` writes this table below its main one.

Per agent and target category: episodes, SR, SPL, the failures split into a *wrong Done*
(the agent said Done beyond the success distance), *out of steps* (the budget ran out) and
*errors* (the episode could not run), the mean shortest path, and the category's *share of the
SPL lost*: ``sum(1 - SPL_i) / N`` over its episodes, N being all of the agent's episodes, so
that the shares add up to ``100 - SPL``.

And where the successes drove: per agent that names its activities
(``EpisodeResult.driven_m``), the metres its successes drove under each against their
shortest paths. A success loses SPL only by driving more than its shortest path; on dev-D
(stop 43) DGN's 362 successes drove 7,478 m against 3,299 m, 5,420 m of it exploring.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

from dgn_ros.sim.evaluation import EpisodeResult, results_by_agent


@dataclass
class CategoryRow:
    """One target category of one agent (percentages in points)."""

    category: str
    episodes: int
    success_rate: float
    spl: float
    wrong_done: int
    out_of_steps: int
    errors: int
    mean_shortest_m: float
    spl_lost_share: float


def failure_kind(r: EpisodeResult) -> str | None:
    """None for a success; else "error", "wrong done" or "out of steps"."""
    if r.success:
        return None
    if r.error:
        return "error"
    return "wrong done" if r.called_done else "out of steps"


def category_breakdown(results: Iterable[EpisodeResult]) -> dict[str, list[CategoryRow]]:
    """agent -> its rows, the categories that cost most SPL first (then by name)."""
    out: dict[str, list[CategoryRow]] = {}
    for agent, rs in results_by_agent(results).items():
        by_cat: dict[str, list[EpisodeResult]] = {}
        for r in rs:
            by_cat.setdefault(r.target_category, []).append(r)
        rows = []
        for cat, cs in by_cat.items():
            kinds = [failure_kind(r) for r in cs]
            rows.append(CategoryRow(
                category=cat, episodes=len(cs),
                success_rate=100.0 * sum(r.success for r in cs) / len(cs),
                spl=100.0 * sum(r.spl for r in cs) / len(cs),
                wrong_done=kinds.count("wrong done"), out_of_steps=kinds.count("out of steps"),
                errors=kinds.count("error"),
                mean_shortest_m=sum(r.shortest_path_length for r in cs) / len(cs),
                spl_lost_share=100.0 * sum(1.0 - r.spl for r in cs) / len(rs)))
        rows.sort(key=lambda row: (-row.spl_lost_share, row.category))
        out[agent] = rows
    return out


def breakdown_markdown(breakdown: dict[str, Sequence[CategoryRow]]) -> str:
    """The breakdown as Markdown: one table per agent."""
    lines = ["## By target category", "",
             "Failures: a wrong Done (said Done beyond the success distance), out of steps "
             "(the budget ran out), errors (the episode could not run). SPL lost: the "
             "category's share of the points the agent's SPL lacks to 100 (the shares add "
             "up to 100 − SPL)."]
    for agent, rows in breakdown.items():
        lines += ["", f"### {agent}", "",
                  "| Category | Episodes | SR (%) | SPL (%) | Wrong Done | Out of steps | "
                  "Errors | Mean shortest path (m) | SPL lost (points) |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for row in rows:
            lines.append(f"| {row.category} | {row.episodes} | {row.success_rate:.1f} | "
                         f"{row.spl:.1f} | {row.wrong_done} | {row.out_of_steps} | "
                         f"{row.errors} | {row.mean_shortest_m:.1f} | "
                         f"{row.spl_lost_share:.1f} |")
    return "\n".join(lines) + "\n"


#: the activities in the order the driving table lists them (others follow, by name)
ACTIVITY_ORDER = ("goal", "prompt", "explore", "other")


@dataclass
class DrivingRow:
    """One agent's successes: their count, shortest paths, what they drove and under what."""

    agent: str
    successes: int
    shortest_m: float
    driven_m: float
    by_activity: dict[str, float]


def driving_breakdown(results: Iterable[EpisodeResult]) -> list[DrivingRow]:
    """A row per agent whose results name activities (``driven_m``), over its successes."""
    rows = []
    for agent, rs in results_by_agent(results).items():
        if not any(r.driven_m for r in rs):
            continue
        won = [r for r in rs if r.success]
        metres: dict[str, float] = {}
        for r in won:
            for key, m in r.driven_m.items():
                metres[key] = metres.get(key, 0.0) + float(m)
        rows.append(DrivingRow(agent, len(won), sum(r.shortest_path_length for r in won),
                               sum(r.path_length for r in won), metres))
    return rows


def driving_markdown(rows: Sequence[DrivingRow]) -> str:
    """The driving breakdown as Markdown ("" when no agent names its activities)."""
    if not rows:
        return ""
    keys = [k for k in ACTIVITY_ORDER if any(k in r.by_activity for r in rows)]
    keys += sorted({k for r in rows for k in r.by_activity} - set(keys))
    lines = ["## Where the successes drove", "",
             "Metres driven by the successful episodes, in all and under each activity the "
             "agent named (goal: to a goal-category instance; prompt: to an instance of another "
             "category, Eq. 5; explore: to a frontier or a place not yet visited; other: a "
             "move under none), against their shortest paths.", "",
             "| Agent | Successes | Shortest paths (m) | Driven (m) | "
             + " | ".join(f"{k} (m)" for k in keys) + " |",
             "| --- | ---: | ---: | ---: | " + " | ".join("---:" for _ in keys) + " |"]
    for r in rows:
        lines.append(f"| {r.agent} | {r.successes} | {r.shortest_m:.1f} | {r.driven_m:.1f} | "
                     + " | ".join(f"{r.by_activity.get(k, 0.0):.1f}" for k in keys) + " |")
    return "\n".join(lines) + "\n"

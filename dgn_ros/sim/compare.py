"""``dgn-eval-compare``: two ``dgn-eval`` runs of the same episodes, episode by episode.

    dgn-eval-compare out/base out/change                  # the same agent, two code versions
    dgn-eval-compare out/eval --agent dgn-no-ekg --agent-b dgn   # what the EKG is worth

A change to the navigator moves many routes both ways, and the SR and SPL of a few hundred
episodes move by a few points with them: the 95 % half-width of one run's SPL is about 6 points
at 136 episodes. Two runs of the same episodes share most of that spread, so the difference
is judged on the paired differences (B - A per episode), whose interval is much narrower.
The tool prints both runs' SR, SPL, mean steps and decision time on the episodes they share,
the paired difference of SR and SPL with its 95 % interval (normal approximation), the
episodes won and lost, and how many other episodes took another route.

Exit code 0; 2 when a folder holds no results of the agent, when the runs share no episode, or
when an episode of one name differs between them (another episodes file).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

#: two-sided 95 % quantile of the standard normal
Z95 = 1.959963984540054


class CompareError(ValueError):
    """Runs that cannot be compared; the message names the folder, agent or episode."""


def ci95_half_width(values: Sequence[float]) -> float:
    """Half-width of the normal-approximation 95 % interval of the mean of ``values`` (the
    unit of the values; 0 for fewer than two values). A success rate is the mean of 0/1
    outcomes, an SPL the mean of per-episode SPLs."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) < 2:
        return 0.0
    return float(Z95 * v.std(ddof=1) / math.sqrt(len(v)))


def load_results(folder: str | Path, agent: str) -> dict[str, dict[str, Any]]:
    """The per-episode results ``dgn-eval`` wrote under ``folder/results/<agent>/``, by
    episode id."""
    results = Path(folder) / "results"
    where = results / agent
    if not where.is_dir():
        have = sorted(p.name for p in results.iterdir() if p.is_dir()) \
            if results.is_dir() else []
        raise CompareError(f"{folder}: no results of agent {agent!r}"
                           + (f" (it has: {', '.join(have)})" if have else
                              " (not a dgn-eval output folder)"))
    out: dict[str, dict[str, Any]] = {}
    for path in sorted(where.glob("*.json")):
        try:
            r = json.loads(path.read_text(encoding="utf-8"))
            eid = str(r["episode_id"])
            out[eid] = {"success": bool(r["success"]), "spl": float(r["spl"]),
                        "steps": int(r["steps"]),
                        "shortest": float(r["shortest_path_length"]),
                        "actions": list(r.get("actions", [])),
                        "decision_ms": float(r.get("decision_ms_mean", 0.0))}
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CompareError(f"{path}: not a dgn-eval episode result ({exc})") from None
    if not out:
        raise CompareError(f"{where}: no episode results")
    return out


@dataclass
class RunStats:
    sr: float          # percent
    spl: float         # percent
    mean_steps: float
    decision_ms: float
    sr_ci95: float     # half-width, percent
    spl_ci95: float


@dataclass
class Comparison:
    episodes: int                  # paired
    only_a: int                    # episodes of A that B lacks
    only_b: int
    a: RunStats
    b: RunStats
    sr_diff: float                 # B - A, percent
    sr_diff_ci95: float
    spl_diff: float
    spl_diff_ci95: float
    won: list[str] = field(default_factory=list)    # successes of B that failed in A
    lost: list[str] = field(default_factory=list)
    other_routes: list[str] = field(default_factory=list)  # other actions, same outcome
    spl_higher: int = 0            # among other_routes
    spl_lower: int = 0


def _stats(rs: list[dict[str, Any]]) -> RunStats:
    succ = [100.0 * r["success"] for r in rs]
    spl = [100.0 * r["spl"] for r in rs]
    # per step over all episodes, as dgn-eval's table gives it (episodes weighted by actions)
    n = np.array([len(r["actions"]) for r in rs], dtype=np.float64)
    ms = np.array([r["decision_ms"] for r in rs], dtype=np.float64)
    return RunStats(sr=float(np.mean(succ)), spl=float(np.mean(spl)),
                    mean_steps=float(np.mean([r["steps"] for r in rs])),
                    decision_ms=float((ms * n).sum() / max(1.0, n.sum())),
                    sr_ci95=ci95_half_width(succ), spl_ci95=ci95_half_width(spl))


def compare(a: dict[str, dict[str, Any]], b: dict[str, dict[str, Any]]) -> Comparison:
    """The paired comparison of two runs' results (:func:`load_results`) on the episodes
    they share. Episodes of one id must be the same episode in both (their shortest path
    length is compared): runs of two episodes files share ids, not episodes."""
    ids = sorted(set(a) & set(b))
    if not ids:
        raise CompareError("the runs share no episode (were they run on one episodes file?)")
    for k in ids:
        if abs(a[k]["shortest"] - b[k]["shortest"]) > 1e-6:
            raise CompareError(f"episode {k}: shortest path {a[k]['shortest']:.2f} m in A, "
                               f"{b[k]['shortest']:.2f} m in B: the runs used other episodes; "
                               "run both on one --episodes-file")
    ra, rb = [a[k] for k in ids], [b[k] for k in ids]
    d_sr = [100.0 * (y["success"] - x["success"]) for x, y in zip(ra, rb)]
    d_spl = [100.0 * (y["spl"] - x["spl"]) for x, y in zip(ra, rb)]
    c = Comparison(episodes=len(ids), only_a=len(set(a) - set(b)), only_b=len(set(b) - set(a)),
                   a=_stats(ra), b=_stats(rb),
                   sr_diff=float(np.mean(d_sr)), sr_diff_ci95=ci95_half_width(d_sr),
                   spl_diff=float(np.mean(d_spl)), spl_diff_ci95=ci95_half_width(d_spl))
    for k in ids:
        x, y = a[k], b[k]
        if y["success"] and not x["success"]:
            c.won.append(k)
        elif x["success"] and not y["success"]:
            c.lost.append(k)
        elif x["actions"] != y["actions"]:
            c.other_routes.append(k)
            c.spl_higher += int(y["spl"] > x["spl"] + 1e-9)
            c.spl_lower += int(y["spl"] < x["spl"] - 1e-9)
    return c


def format_comparison(c: Comparison, name_a: str, name_b: str,
                      a: dict[str, dict[str, Any]] | None = None,
                      b: dict[str, dict[str, Any]] | None = None) -> str:
    """The comparison as text; with ``a`` and ``b`` also each changed episode's outcome."""
    extra = "" if not (c.only_a or c.only_b) else \
        f" (left out: {c.only_a} only in A, {c.only_b} only in B)"
    lines = [f"A: {name_a}", f"B: {name_b}", f"paired episodes: {c.episodes}{extra}", "",
             "      SR %           SPL %          mean steps  decision ms/step"]
    for tag, s in (("A", c.a), ("B", c.b)):
        lines.append(f"{tag:5} {s.sr:5.1f} ± {s.sr_ci95:4.1f}   {s.spl:5.1f} ± {s.spl_ci95:4.1f}"
                     f"   {s.mean_steps:10.1f}  {s.decision_ms:16.2f}")
    lines.append(f"B - A {c.sr_diff:+5.1f} ± {c.sr_diff_ci95:4.1f}   "
                 f"{c.spl_diff:+5.1f} ± {c.spl_diff_ci95:4.1f}   "
                 f"{c.b.mean_steps - c.a.mean_steps:+10.1f}  "
                 f"{c.b.decision_ms - c.a.decision_ms:+16.2f}")
    lines += ["(± : 95 % interval, normal approximation; B - A over the paired differences)", "",
              f"won by B ({len(c.won)}): {', '.join(c.won) or '-'}",
              f"lost by B ({len(c.lost)}): {', '.join(c.lost) or '-'}",
              f"other routes: {len(c.other_routes)} (SPL higher in {c.spl_higher}, "
              f"lower in {c.spl_lower})"]
    if a is not None and b is not None:
        for k in c.won + c.lost + c.other_routes:
            x, y = a[k], b[k]
            lines.append(f"  {k}: {'S' if x['success'] else 'F'} {x['spl']:.3f} {x['steps']} "
                         f"-> {'S' if y['success'] else 'F'} {y['spl']:.3f} {y['steps']}")
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dgn-eval-compare", description=__doc__.split("\n\n")[0])
    p.add_argument("a", help="dgn-eval output folder of the baseline (A)")
    p.add_argument("b", help="dgn-eval output folder of the change (B); may be A itself")
    p.add_argument("--agent", default="dgn", help="agent of A (default: dgn)")
    p.add_argument("--agent-b", default=None, help="agent of B (default: --agent)")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="list each episode won, lost or driven another way")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    agent_b = args.agent_b or args.agent
    try:
        a = load_results(args.a, args.agent)
        b = load_results(args.b, agent_b)
        c = compare(a, b)
    except CompareError as exc:
        print(f"dgn-eval-compare: error: {exc}", file=sys.stderr)
        return 2
    print(format_comparison(c, f"{args.a} ({args.agent})", f"{args.b} ({agent_b})",
                            *((a, b) if args.verbose else (None, None))), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""SR and SPL with 95% intervals, and the splits every table is shown by (paper §6.1).

SPL follows Anderson et al. 2018 ("On Evaluation of Embodied Navigation
Agents"): SPL_i = S_i * l_i / max(p_i, l_i), with S_i success, p_i the length
of the path the agent walked and l_i the shortest-path length from the start
to where success is declared. SR and SPL are the means over episodes: fractions in [0, 1] in this
module, in `summary.json` and in every record; the command line and the tables print them in percent.

The kit's l (`spl_reference`, stored in every episode record as
`spl_reference`): the shortest path from the start to the *success region*,
every navigable point within d (`success_distance`, 1 m) of a success
position: the goal point, or for object goals any viewpoint of any instance
(exactly where the evaluator declares success). It is measured on the grid
the geodesic is measured on (the level's 5 cm planning grid), from the
start's cell to the nearest free cell whose centre is within d of a success
position, over moves to cells up to 3 cells away (`reference_graph`): the
geodesic's 8 moves overestimate a straight line by up to 8.2%, so an agent
walking straight would score 1.0 by construction; the 32 moves leave at most
1.3%.
It lives in `geometry.pathlength` (`spl_reference`, `success_region`,
`reference_graph`, `MOVES32`, re-exported here) and `sim.episode`
(`Episode.spl_reference`, with the fallback of `episode_spl_reference`), so
that the simulator's `FloVerseEnv.spl()` / `info["spl"]` and the evaluator's
records give the same SPL.

Why not the geodesic to the goal point, habitat's PointNav l: habitat's
success radius is 0.2 m, where the difference is small; with d = 1 m an agent
that walks the shortest way stops about 1 m short of the goal, so p < l and
it scores 1.0 whatever its detours up to ~1 m: in the kit's first results not
one PointNav success of ThreeDiff or of A* on the plan had SPL below 1, and
the SPL column repeated SR. With l to the region, the shortest path scores ~1
and a path twice as long 0.5. The region is Euclidean, as success is: where
the goal is less than d from the far side of a wall, the region reaches
there, and an agent that walks round to the goal point scores what that
detour costs.

Intervals (95%):
- SR: the Wilson score interval (exact-coverage behaviour near 0 and 1, where
  the normal interval leaves [0, 1]);
- SPL: mean +- 1.96 standard errors (SPL is a bounded mean; with n >= 30 the
  normal approximation is fine), clipped to [0, 1].

Splits:
- difficulty: the ratio geodesic / straight-line distance of the episode's
  start to its goal. habitat's PointNav sets drop episodes under 1.1 as too
  easy; the floor plan can only help where the straight line is blocked, so
  results are shown in bins (`DIFFICULTY_BINS`);
- ObjectNav (and ImageNav) by seen / unseen category (`category_seen`).

Two agents are compared on the episodes both ran (`paired`): SR on those, the
episodes only one of them solved, and the exact McNemar test on those
discordant episodes (a two-sided binomial test with p = 1/2): with 60-200
episodes an SR gap of 5-10 points is often noise, and this says how often.

That test knows only the episodes' noise: it asks whether *this* trained
planner beats *that* one. Two training runs of one recipe that differ only in
their seed can differ as much as two recipes do, so a recipe is compared with
another over several seeds (`across_runs`): the gain of each pair of runs, and
a one-sample t-test of their mean against 0 with the seeds as the unit.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np

# The l of SPL is computed in the geometry layer, so that the simulator's env (`info["spl"]`) and the
# evaluator measure one and the same l; these names are the evaluator's view of it.
from ..geometry.pathlength import MOVES32, reference_graph, spl, spl_reference, success_region  # noqa: F401
from ..geometry.pathlength import cached_reference_graph as _graph  # noqa: F401

Z95 = 1.959963984540054
DIFFICULTY_BINS = ((1.0, 1.1, "easy (<1.1)"), (1.1, 1.5, "medium (1.1-1.5)"), (1.5, math.inf, "hard (>=1.5)"))


def episode_spl_reference(episode, free: np.ndarray, frame, graph=None) -> float:
    """`spl_reference` of an `Episode` on the planning grid, metres: `Episode.spl_reference`, the one the
    simulator's env gives too (falls back to the episode's geodesic where the grid finds no way in)."""
    return episode.spl_reference(free, frame, graph)


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """(low, high) Wilson score interval of a proportion; (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values, z: float = Z95, lo: float = 0.0, hi: float = 1.0) -> tuple[float, float]:
    """(low, high) normal interval of a mean, clipped to [lo, hi]; the whole range for n < 2."""
    v = np.asarray(values, float)
    if len(v) < 2:
        return lo, hi
    half = z * v.std(ddof=1) / math.sqrt(len(v))
    return max(lo, float(v.mean() - half)), min(hi, float(v.mean() + half))


def difficulty(geodesic: float, straight: float) -> float:
    """geodesic / straight-line distance (>= 1; inf when the straight-line distance is 0)."""
    return float(geodesic) / float(straight) if straight > 0 else math.inf


def difficulty_bin(ratio: float) -> str:
    """The name of the DIFFICULTY_BINS bin a `difficulty` ratio falls in ("easy (<1.1)", ...); below 1 is easy."""
    for lo, hi, name in DIFFICULTY_BINS:
        if lo <= ratio < hi or (lo == 1.0 and ratio < hi):
            return name
    return DIFFICULTY_BINS[-1][2]


def summarize(records: list[dict]) -> dict:
    """n, SR, SPL with 95% intervals, mean collisions and steps, and failure causes of episode records.

    records: dicts with at least success (bool), spl (in [0, 1]), collisions, steps (executed
    waypoints) and failure ("" on success), as `protocol.record` writes them.
    Returns {"n", "sr", "sr_ci95" [low, high] (Wilson), "spl", "spl_ci95" [low, high] (normal),
    "collisions_mean", "steps_mean", "failures" {cause: count}}: fractions, not percent; {"n": 0} for none.
    """
    n = len(records)
    if n == 0:
        return {"n": 0}
    succ = [bool(r["success"]) for r in records]
    spls = [float(r["spl"]) for r in records]
    k = sum(succ)
    return {"n": n, "sr": k / n, "sr_ci95": list(wilson_interval(k, n)),
            "spl": float(np.mean(spls)), "spl_ci95": list(mean_interval(spls)),
            "collisions_mean": float(np.mean([r["collisions"] for r in records])),
            "steps_mean": float(np.mean([r["steps"] for r in records])),
            "failures": dict(sorted(Counter(r["failure"] for r in records if r["failure"]).items()))}


def summarize_by(records: list[dict]) -> dict:
    """{goal_type: summarize(...) plus "by_difficulty" and, for object/image goals, "by_category"}.

    records: episode records with goal_type, difficulty (geodesic / straight-line distance) and, for
    object and image goals, category_seen. "by_difficulty" holds one `summarize` per DIFFICULTY_BINS name;
    "by_category" one for "seen" and one for "unseen" categories. This is the "by_goal_type" entry of an
    evaluation's summary (`runner.evaluate`'s return and OUT/summary.json), which adds the agent, its
    labels and the episode counts around it. SR and SPL are fractions in [0, 1] here and in every record;
    the command line and the tables print them in percent.
    """
    out = {}
    for g in sorted({r["goal_type"] for r in records}):
        rs = [r for r in records if r["goal_type"] == g]
        s = summarize(rs)
        s["by_difficulty"] = {name: summarize([r for r in rs if difficulty_bin(r["difficulty"]) == name])
                              for _, _, name in DIFFICULTY_BINS}
        if g != "point":
            s["by_category"] = {name: summarize([r for r in rs if r.get("category_seen") is want])
                                for name, want in (("seen", True), ("unseen", False))}
        out[g] = s
    return out


def mcnemar_p(only_a: int, only_b: int) -> float:
    """Exact two-sided McNemar p-value of `only_a` against `only_b` discordant episodes (1.0 when none)."""
    d, k = only_a + only_b, min(only_a, only_b)
    return min(1.0, 2 * sum(math.comb(d, i) for i in range(k + 1)) / 2 ** d) if d else 1.0


def paired(a: list[dict], b: list[dict]) -> dict:
    """Agents a and b on the episodes both ran (matched by episode_id).

    Returns {n, sr_a, sr_b (fractions), only_a, only_b (episodes solved by one of them), p (exact two-sided
    McNemar p-value on the discordant episodes; 1.0 when there are none)}.
    """
    sa = {r["episode_id"]: bool(r["success"]) for r in a}
    sb = {r["episode_id"]: bool(r["success"]) for r in b}
    common = sorted(set(sa) & set(sb))
    n = len(common)
    only_a = sum(sa[e] and not sb[e] for e in common)
    only_b = sum(sb[e] and not sa[e] for e in common)
    p = mcnemar_p(only_a, only_b)
    return {"n": n, "sr_a": sum(sa[e] for e in common) / n if n else 0.0,
            "sr_b": sum(sb[e] for e in common) / n if n else 0.0, "only_a": only_a, "only_b": only_b, "p": p}


def across_runs(pairs) -> dict:
    """Recipe b against recipe a over k training seeds: `pairs` is [(records_a, records_b), ...], one pair of
    runs per seed, each pair compared on the episodes both ran (`paired`).

    Returns {k, gains (sr_b - sr_a of each pair, fractions, in the order given), mean, sd (the sample SD of
    the gains; 0.0 for k = 1), p (two-sided one-sample t-test of the gains' mean against 0 with k - 1 degrees
    of freedom: the runs' noise as well as the episodes'; 1.0 for k < 2, and 0.0 or 1.0 where every gain is
    the same), only_a, only_b (the discordant episodes summed over the pairs), p_pooled (the exact McNemar
    test on those sums: the episodes' noise only)}.
    """
    from scipy.stats import t as student_t

    tests = [paired(a, b) for a, b in pairs]
    if not tests:
        raise ValueError("across_runs needs at least one pair of runs")
    gains = [t["sr_b"] - t["sr_a"] for t in tests]
    k, mean = len(gains), float(np.mean(gains))
    sd = float(np.std(gains, ddof=1)) if k > 1 else 0.0
    if k < 2:
        p = 1.0
    elif sd < 1e-12:
        p = 0.0 if abs(mean) > 1e-12 else 1.0
    else:
        p = float(2 * student_t.sf(abs(mean) / (sd / math.sqrt(k)), k - 1))
    only_a, only_b = sum(t["only_a"] for t in tests), sum(t["only_b"] for t in tests)
    return {"k": k, "gains": gains, "mean": mean, "sd": sd, "p": p, "only_a": only_a, "only_b": only_b,
            "p_pooled": mcnemar_p(only_a, only_b)}

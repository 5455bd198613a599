"""The sampler grid: how few denoising steps and samples a learned agent can take in closed loop.

The planner is trained with 10 DDPM steps and the paper samples 30 trajectories of 10 steps per inference
(`ProtocolConfig().paper_sampling()`; the kit's default draws 16). The same epsilon network can be
sampled with DDIM or DPM-Solver in fewer steps (`models.diffusion.SAMPLERS`), and with fewer samples. Each
setting of the grid is one `evaluate` run of the same agent on the same episodes, so the settings are
compared episode by episode against the paper's preset (`metrics.paired`, exact McNemar) under each
aggregation (the paper's mean and the kit's seen check).

`grid_runs` makes the runs (one `EvalRun` each, output folder OUT/AGGREGATION/SAMPLER_K_nN), `grid_rows`
reads their records back into rows, `grid_markdown` renders them. `python -m floverse_lite.bench samplers`
runs the grid and writes the table; tune it on development apartments (seeds 70000 and up) only.

The closed-loop table holds no times: an episode's recorded `seconds` include its lock-step batch mates'
turns and whatever load the machine had. The cost of a setting is the planner's time per inference,
which `bench planner --sampler S --denoise-steps K --samples N` measures beside the preset in one run;
the table gives the inferences and waypoints per episode that it multiplies.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from ..evaluation.metrics import paired, summarize
from ..evaluation.runner import EvalConfig, folder_records
from ..evaluation.tables import p_text
from .commands import EvalRun

PRESET = ("ddpm", 10, 30)                                   # the paper's 30 samples x 10 DDPM steps
GRID_STEPS = (("ddpm", 10), ("ddim", 5), ("ddim", 3), ("ddim", 2))
GRID_SAMPLES = (30, 16, 8)
AGGREGATIONS = ("mean", "seen")


@dataclass(frozen=True)
class SamplerSetting:
    """One point of the grid: a sampler, its denoising steps K and the samples N per inference."""

    sampler: str
    steps: int
    n_samples: int

    @property
    def name(self) -> str:
        return f"{self.sampler}_{self.steps}_n{self.n_samples}"

    @property
    def label(self) -> str:
        paper = " (paper's preset)" if self.key == PRESET else ""
        return f"{self.sampler.upper()} {self.steps} steps x {self.n_samples} samples{paper}"

    @property
    def key(self) -> tuple:
        return (self.sampler, self.steps, self.n_samples)


def grid_settings(steps=GRID_STEPS, samples=GRID_SAMPLES) -> list[SamplerSetting]:
    """Every (sampler, K) of `steps` with every N of `samples`, the paper's preset first."""
    out = [SamplerSetting(s, k, n) for s, k in steps for n in samples]
    return sorted(out, key=lambda s: s.key != PRESET)


def grid_runs(agent: str, scenes: str, out, base: EvalConfig, settings=None, aggregations=AGGREGATIONS,
              workers: int = 1, device: str = "auto") -> list[tuple[str, SamplerSetting, EvalRun]]:
    """(aggregation, setting, run) for every aggregation and setting, on `base`'s episodes.

    Every run differs from `base` only in its protocol's aggregation, sampler, denoise_steps and
    n_samples, so all of them draw the same episodes. Output folders: OUT/AGGREGATION/SETTING.NAME.
    """
    runs = []
    for agg in aggregations:
        for s in settings or grid_settings():
            protocol = replace(base.protocol, aggregation=agg, sampler=s.sampler, n_samples=s.n_samples,
                               denoise_steps=None if s.key == PRESET else s.steps)
            run = EvalRun(agent=agent, scenes=str(scenes), out=str(Path(out) / agg / s.name),
                          config=replace(base, protocol=protocol), workers=workers, device=device)
            runs.append((agg, s, run))
    return runs


def grid_rows(runs) -> list[dict]:
    """One row per run with records: SR, SPL (percent), collisions, waypoints and inferences per episode,
    and the paired comparison with the paper's preset under the same aggregation (None for the preset
    itself or where the preset has no records)."""
    records = {(agg, s.key): folder_records(run.out) for agg, s, run in runs}
    rows = []
    for agg, s, run in runs:
        rs = records[(agg, s.key)]
        if not rs:
            continue
        summ = summarize(rs)
        base = records.get((agg, PRESET), [])
        cmp = paired(rs, base) if base and s.key != PRESET else None
        rows.append({"aggregation": agg, "setting": s, "n": summ["n"], "sr": 100 * summ["sr"],
                     "spl": 100 * summ["spl"], "collisions": summ["collisions_mean"],
                     "waypoints": summ["steps_mean"], "inferences": sum(r["inferences"] for r in rs) / len(rs),
                     "collision_failures": sum(r["failure"] == "collisions" for r in rs), "paired": cmp})
    return rows


def grid_markdown(rows) -> str:
    """The rows as one Markdown table per aggregation (the paper's mean of N, the kit's seen check)."""
    names = {"mean": "ThreeDiff's aggregation: the mean of N samples (paper)",
             "seen": "the seen check over N samples (kit)"}
    out = []
    for agg in dict.fromkeys(r["aggregation"] for r in rows):
        out += [f"**{names.get(agg, agg)}**", "",
                "| sampler, steps x samples | n | SR % | SPL % | collisions / episode | collision failures "
                "| waypoints / episode | inferences / episode | SR vs preset (paired) | p |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for r in (r for r in rows if r["aggregation"] == agg):
            c = r["paired"]
            vs = (f"{100 * (c['sr_a'] - c['sr_b']):+.1f} ({c['only_a']} won, {c['only_b']} lost)", p_text(c["p"])) \
                if c else ("", "")
            out.append(f"| {r['setting'].label} | {r['n']} | {r['sr']:.1f} | {r['spl']:.1f} | {r['collisions']:.2f} "
                       f"| {r['collision_failures']} | {r['waypoints']:.0f} | {r['inferences']:.1f} "
                       f"| {vs[0]} | {vs[1]} |")
        out.append("")
    return "\n".join(out)


def bundle_folder(src, dst, root=None) -> bool:
    """Copy one evaluation folder's records to `dst` as the kit bundles results: episodes.jsonl.gz without the
    walked positions (a few kB a run), with summary.json and run.json beside, the agent's checkpoint path in
    run.json written relative to the repository when it lies inside it, else relative to `root` (a run folder
    whose checkpoints/ the agent came from) when it lies inside that, else as its file name alone: no machine's
    absolute path is bundled. False, writing nothing, when `src` has no records."""
    import gzip
    import json

    from ..fileio import atomic_write, atomic_write_json
    from ..samples import SAMPLES_DIR

    rs = folder_records(src)
    if not rs:
        return False
    src, dst = Path(src), Path(dst)
    dst.mkdir(parents=True, exist_ok=True)
    lines = "".join(json.dumps({k: v for k, v in r.items() if k != "positions"}) + "\n" for r in rs)
    atomic_write(dst / "episodes.jsonl.gz", gzip.compress(lines.encode(), mtime=0))
    if (src / "summary.json").is_file():
        atomic_write(dst / "summary.json", (src / "summary.json").read_bytes())
    if (src / "run.json").is_file():
        run = json.loads((src / "run.json").read_text())
        where = Path((run.get("fingerprint") or {}).get("path", ""))
        if where.is_absolute():
            base = next((b for b in (SAMPLES_DIR.parent, root) if b is not None and where.is_relative_to(b)), None)
            run["fingerprint"]["path"] = where.relative_to(base).as_posix() if base is not None else where.name
        atomic_write_json(dst / "run.json", run)
    return True


def bundle_records(runs, dst) -> list[Path]:
    """`bundle_folder` of each run to dst/AGGREGATION/SETTING; returns the folders written (runs without
    records are skipped)."""
    return [Path(dst) / agg / s.name for agg, s, run in runs if bundle_folder(run.out, Path(dst) / agg / s.name)]


def network_calls(setting: SamplerSetting) -> int:
    """U-Net rows per inference of one episode: denoising steps x samples (the preset: 10 x 30 = 300)."""
    return setting.steps * setting.n_samples


def grid_reading(rows, max_drop: float = 2.0, min_p: float = 0.2) -> list[str]:
    """One sentence per aggregation: which settings keep SR within noise of the preset (at most `max_drop`
    points lower and paired p above `min_p`), cheapest first, and which fall out of it."""
    out = []
    for agg in dict.fromkeys(r["aggregation"] for r in rows):
        rs = [r for r in rows if r["aggregation"] == agg and r["paired"]]
        if not rs:
            continue
        ok = sorted((r for r in rs if round(100 * (r["paired"]["sr_a"] - r["paired"]["sr_b"]), 6) >= -max_drop
                     and r["paired"]["p"] > min_p), key=lambda r: network_calls(r["setting"]))
        low = [r for r in rs if r not in ok]
        name = "the mean" if agg == "mean" else f"the {agg} check" if agg == "seen" else agg
        keep = ", ".join(f"{r['setting'].sampler.upper()} {r['setting'].steps} x {r['setting'].n_samples} "
                         f"({network_calls(r['setting']) / network_calls(SamplerSetting(*PRESET)):.2f} of the "
                         f"preset's network rows, n {r['paired']['n']})" for r in ok) or "none"
        out.append(f"With {name}: within {max_drop:g} points of the preset and p > {min_p:g}: {keep}; "
                   f"{len(low)} of {len(rs)} settings below that.")
    return out

"""The results page of a reproduction: DIR/results.md and DIR/sweeps.png from the records under DIR.

`write_results(DIR, ...)` reads DIR/eval/<goal>/<agent>/ (`tables.rows_from_folder`), DIR/sweeps/, the sequence
runs of DIR/sequences/<agent>/ (Table 6, `tables.sequence_table`) and the
stage times (the job times of DIR/jobs/, `jobs.stage_times`, written to DIR/stages.md; without DIR/jobs/, the
DIR/stages.md a run left, as bundled), and writes the paper-style tables (`tables.paper_tables`), the sweep
tables (`tables.sweep_tables`) and the stage times to the page (DIR/results.md, or `page`) and the sweep curves
to DIR/sweeps.png. The page is made from the records only, so the same records give the same page: the
bundled full run's page is docs/results.md, `reproduce --out data_samples/results/full --tables-only --page
docs/results.md`.
"""
from __future__ import annotations

import os
from pathlib import Path

from .jobs import stage_table, stage_times


def write_results(out, shown_out: str, tables_only: bool, quick: bool = False, workers: int = 2,
                  page=None, shown_page: str | None = None) -> Path:
    """Write the results page of folder `out` (and DIR/sweeps.png, DIR/stages.md when there are sweeps, job
    times); returns the page's path. page: the file to write (default DIR/results.md); shown_page: how the
    command line named it (default `page`). Its heading names the command that made it: `reproduce --out
    shown_out` with `--tables-only` (tables_only; with `--page shown_page` when a page was given), or the run
    itself (`--quick` when quick, `workers` jobs at a time); the sweep picture is linked relative to the page.
    FloverseError when `out` holds no evaluation summaries."""
    import platform

    from ..errors import FloverseError
    from ..evaluation.sweeps import curves_from_folder
    from ..evaluation.tables import (learned_names, paper_tables, row_title, rows_from_folder, sequence_paired,
                                     sequence_table, sweep_tables)
    from ..fileio import atomic_write

    out = Path(out)
    rows = rows_from_folder(out / "eval")
    if not rows:
        raise FloverseError(f"no evaluation summaries under {out / 'eval'}/<goal>/<agent>/summary.json")
    times = stage_times(out / "jobs") if (out / "jobs").is_dir() else {}
    default_page = page is None or Path(page) == out / "results.md"
    page = out / "results.md" if page is None else Path(page)
    shown_page = f"{shown_out}/results.md" if default_page else str(page) if shown_page is None else shown_page
    if tables_only:
        line = f"python -m floverse_lite reproduce --out {shown_out} --tables-only" + (
            "" if default_page else f" --page {shown_page}")
        parts = ["# floverse-lite results", "",
                 f"Tables written by `{line}` from the evaluations in {shown_out}/eval/<goal>/<agent>/ (each "
                 "folder's run.json holds the settings that made it). SR and SPL are in percent, with the 95% "
                 "interval of SR and the episode count n. A row named after the paper's method or one of its "
                 "ablations (ThreeDiff, w/o F, the single-modality planners, the joint refiner, the refiner "
                 "trained behind the frozen planner) is that method as the kit trains it; a row in italics, "
                 "*paper: ...*, is the paper's number (HM3D); the seen-obstacle check, the floor-plan views' ablation, the A* agents and the robustness sweeps are the kit's "
                 "own.", ""]
    else:
        parts = [f"# floverse-lite reproduction ({'quick smoke run' if quick else 'full run'})", "",
                 f"Command: `python -m floverse_lite reproduce --out {shown_out}{' --quick' if quick else ''}`"
                 f" on {platform.processor() or platform.machine()} ({os.cpu_count()} CPUs), Python "
                 f"{platform.python_version()}, {workers} jobs at a time.", ""]
    if times:
        atomic_write(out / "stages.md", stage_table(times).encode())
    stages = (out / "stages.md").read_text() if times or (out / "stages.md").is_file() else ""
    if stages:
        parts += ["**Stage times** (wall: while at least one of the stage's jobs ran; job minutes summed over "
                  "its jobs, one core each)", "", stages]
    tables = paper_tables(rows, learned_names(rows), out / "eval")
    six = [t for t in (sequence_table(out / "sequences"), sequence_paired(out / "sequences")) if t]
    for key, table in tables.items():            # the paper's Table 6 (sequences of goals) after its Table 5
        parts += [table] + (six if key == "table5" else [])
    parts += sweep_tables(out / "sweeps").values()
    curves = {s: {row_title(a): c for a, c in by.items()} for s, by in curves_from_folder(out / "sweeps").items()}
    if curves:
        _save_sweeps_png(out / "sweeps.png", curves)
        picture = os.path.relpath(Path(shown_out) / "sweeps.png", Path(shown_page).parent)
        parts += ["**The robustness sweeps as curves**", "", f"![PointNav SR under each perturbation]({picture})", ""]
    atomic_write(page, "\n".join(parts).encode())
    return page


def _save_sweeps_png(path: Path, curves: dict) -> None:
    """The sweep curves ({sweep: {row title: curve}}) as one PNG at `path` (`plots.plot_sweeps`)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..evaluation.sweeps import UNITS
    from ..plots import plot_sweeps

    fig = plot_sweeps(curves, UNITS)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    from ..fileio import atomic_write

    atomic_write(path, buf.getvalue())


def bundle_run(src, dst) -> list[Path]:
    """Copy the records of a `reproduce` folder `src` to `dst` as data_samples/results/full holds them: every
    evaluation folder under eval/, sweeps/ and sequences/ (`samplers.bundle_folder`: the episodes without their
    walked positions, summary.json, run.json with the agent's checkpoint path relative to `src`; not_made.jsonl,
    the episodes that could not be drawn), stages.md, sweeps.png, and each planner's training log
    checkpoints/NAME/log.csv (never a checkpoint). Returns the evaluation folders written, in sorted order.
    FloverseError when `src` holds no evaluation records."""
    from ..errors import FloverseError
    from ..fileio import atomic_write
    from .samplers import bundle_folder

    src, dst = Path(src), Path(dst)
    made = []
    for part in ("eval", "sweeps", "sequences"):
        folders = sorted({p.parent for p in (src / part).rglob("episodes*.jsonl*")}) if (src / part).is_dir() else []
        made += [dst / f.relative_to(src) for f in folders if bundle_folder(f, dst / f.relative_to(src), root=src)]
        for f in folders:                           # the episodes that could not be drawn, and why
            if (f / "not_made.jsonl").is_file() and (dst / f.relative_to(src)).is_dir():
                atomic_write(dst / f.relative_to(src) / "not_made.jsonl", (f / "not_made.jsonl").read_bytes())
    if not made:
        raise FloverseError(f"{src} holds no evaluation records under eval/, sweeps/ or sequences/: not a "
                            "`reproduce` folder, or none of its evaluations ran")
    for name in ("stages.md", "sweeps.png"):
        if (src / name).is_file():
            atomic_write(dst / name, (src / name).read_bytes())
    for log in sorted((src / "checkpoints").glob("*/log.csv")):
        (dst / log.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
        atomic_write(dst / log.relative_to(src), log.read_bytes())
    return made


def ship_planners(src, samples) -> list[Path]:
    """Copy the planners a `reproduce` folder `src` made for shipping into the samples folder `samples` as
    data_samples/ holds them: each `reproduction.SHIPPED` planner's shipped file checkpoints/NAME/NAME.pt (the
    file the run's jobs read) to NAME.pt with its training log as NAME_log.csv, and the refiner stage's kept
    snapshot checkpoints/FRAME/refiner_STEP.pt to checkpoints/threediff_refiner.pt. Returns the files written.
    FloverseError naming every missing file before anything is written (a run whose jobs have not all made them)."""
    from ..errors import FloverseError
    from ..evaluation.variants import FRAME
    from ..fileio import atomic_write
    from .reproduction import REFINER_SNAPSHOT, SHIPPED

    src, samples = Path(src), Path(samples)
    ck = src / "checkpoints"
    pairs = [p for n in SHIPPED for p in ((ck / n / f"{n}.pt", samples / f"{n}.pt"),
                                          (ck / n / "log.csv", samples / f"{n}_log.csv"))]
    pairs.append((ck / FRAME / f"refiner_{REFINER_SNAPSHOT}.pt", samples / "checkpoints" / "threediff_refiner.pt"))
    missing = [str(a) for a, _ in pairs if not a.is_file()]
    if missing:
        raise FloverseError(f"{src} lacks {', '.join(missing)}: its planners' jobs have not all finished "
                            "(rerun `reproduce --out` with the same options to finish them)")
    for a, b in pairs:
        b.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(b, a.read_bytes())
    return [b for _, b in pairs]

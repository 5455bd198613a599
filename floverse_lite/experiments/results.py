"""The results page of a reproduction: DIR/results.md and DIR/sweeps.png from the records under DIR.

`write_results(DIR, ...)` reads DIR/eval/<goal>/<agent>/ (`tables.rows_from_folder`), DIR/sweeps/ and, when
there, the job times of DIR/jobs/ (`jobs.stage_times`), and writes the paper-style tables
(`tables.paper_tables`), the sweep tables (`tables.sweep_tables`) and the stage times to DIR/results.md, the
sweep curves to DIR/sweeps.png and the stage times alone to DIR/stages.md. The page is made from the records
only, so the same records give the same tables.
"""
from __future__ import annotations

import os
from pathlib import Path

from .jobs import stage_table, stage_times


def write_results(out, shown_out: str, tables_only: bool, quick: bool = False, workers: int = 2) -> Path:
    """Write DIR/results.md (and DIR/sweeps.png, DIR/stages.md when there are sweeps, job times) for folder
    `out`; returns the path of results.md. Its heading names the command that made it: `reproduce --out
    shown_out` with `--tables-only` (tables_only), or the run itself (`--quick` when quick, `workers` jobs at a
    time). FloverseError when `out` holds no evaluation summaries."""
    import platform

    from ..errors import FloverseError
    from ..evaluation.sweeps import curves_from_folder
    from ..evaluation.tables import learned_names, paper_tables, row_title, rows_from_folder, sweep_tables
    from ..fileio import atomic_write

    out = Path(out)
    rows = rows_from_folder(out / "eval")
    if not rows:
        raise FloverseError(f"no evaluation summaries under {out / 'eval'}/<goal>/<agent>/summary.json")
    times = stage_times(out / "jobs") if (out / "jobs").is_dir() else {}
    if tables_only:
        parts = ["# floverse-lite results", "",
                 f"Tables written by `python -m floverse_lite reproduce --out {shown_out} --tables-only` from the "
                 f"evaluations in {out / 'eval'}/<goal>/<agent>/ (each folder's run.json holds the settings "
                 "that made it).", ""]
    else:
        parts = [f"# floverse-lite reproduction ({'quick smoke run' if quick else 'full run'})", "",
                 f"Command: `python -m floverse_lite reproduce --out {shown_out}{' --quick' if quick else ''}`"
                 f" on {platform.processor() or platform.machine()} ({os.cpu_count()} CPUs), Python "
                 f"{platform.python_version()}, {workers} jobs at a time.", ""]
    if times:
        parts += ["**Stage times** (wall: while at least one of the stage's jobs ran; job minutes summed over "
                  "its jobs, one core each)", "", stage_table(times)]
        atomic_write(out / "stages.md", stage_table(times).encode())
    parts += paper_tables(rows, learned_names(rows), out / "eval").values()
    parts += sweep_tables(out / "sweeps").values()
    atomic_write(out / "results.md", "\n".join(parts).encode())
    curves = {s: {row_title(a): c for a, c in by.items()} for s, by in curves_from_folder(out / "sweeps").items()}
    if curves:
        _save_sweeps_png(out / "sweeps.png", curves)
    return out / "results.md"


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

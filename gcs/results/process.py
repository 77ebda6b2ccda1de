"""The one call that turns a run directory's logs into ``metrics.json`` and the figures.

It sits apart from :mod:`gcs.results.report` so that the figures (which read the report's ``Run``)
and the report do not import each other.
"""

from __future__ import annotations

from pathlib import Path

from gcs.results.report import RunSpec, load_run, write_metrics


def process_run(run_dir: str | Path, figures: bool = True, spec: RunSpec | None = None) -> list[Path]:
    """Write ``metrics.json`` and (optionally) the figures of a run directory; returns the files written.

    This is the one call the supervisor makes at the end of a mission, and what
    ``swarm-gcs plot DIR`` runs.
    """
    run = load_run(run_dir, spec)
    written = [write_metrics(run)]
    if figures:
        from gcs.results.plots import render_figures  # matplotlib costs ~0.5 s to import

        written += render_figures(run)
    return written

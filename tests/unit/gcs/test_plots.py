"""The figures of a run are drawn, non-empty, of the documented size, and only where they apply."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from gcs.results.plots import DPI, render_figures
from gcs.results.report import RunSpec, load_run
from protocols.world import Circle, Polygon, Segment
from tests.unit.gcs import results_synthetic as synthetic

SIZES_IN = {
    "trajectories_3d.png": (8, 6),
    "formation_errors.png": (9, 8),
    "wind.png": (9, 6),
    "top_view.png": (8, 8),
}

OBSTACLES = (
    Circle(center_m=(6.0, 5.0), radius_m=1.5),
    Segment(start_m=(-8.0, 2.0), end_m=(-5.0, 8.0), thickness_m=0.5),
    Segment(start_m=(-8.0, -2.0), end_m=(-5.0, -2.0)),
    Polygon(vertices_m=[(4.0, -4.0), (7.0, -4.0), (6.0, -1.0)]),
)


@pytest.fixture(scope="module")
def obstacle_run(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    line = {2: (0.0, -2.0, 0.0), 3: (0.0, -4.0, 0.0), 4: (0.0, -6.0, 0.0)}
    directory = synthetic.write_run(
        tmp_path_factory.mktemp("obstacles"),
        duration_s=6.0,
        wind_enu_mps=lambda t: np.array([0.5 * math.sin(t), 0.2, -0.1]),
        epochs=[
            synthetic.epoch_record(0, 0, "diamond", synthetic.OFFSETS, "start"),
            synthetic.epoch_record(3_000_000, 1, "line", line, "gap"),
        ],
    )
    spec = RunSpec(goal_enu_m=(0.0, 3.0, 5.0), obstacles=OBSTACLES, obstacle_margin_m=1.0)
    return render_figures(load_run(directory, spec))


def test_every_figure_of_an_obstacle_run_is_drawn_at_its_size(obstacle_run: list[Path]) -> None:
    names = sorted(p.name for p in obstacle_run)
    assert names == sorted([*SIZES_IN, "team_errors.png"])
    for path in obstacle_run:
        image = imread(path)
        assert image.ndim == 3
        if path.name in SIZES_IN:
            width, height = SIZES_IN[path.name]
            assert image.shape[:2] == (height * DPI, width * DPI)
        assert image[..., :3].std() > 0.05, f"{path.name} is blank"


def test_a_calm_run_without_obstacles_gets_only_the_trajectory_and_error_figures(tmp_path: Path) -> None:
    directory = synthetic.write_run(tmp_path, duration_s=1.0)
    written = render_figures(load_run(directory, RunSpec()))
    assert [p.name for p in written] == ["trajectories_3d.png", "formation_errors.png"]
    assert all(p.stat().st_size > 10_000 for p in written)


def test_a_vehicle_that_never_reported_leaves_a_gap_not_an_error(tmp_path: Path) -> None:
    """Warnings are errors in this suite, so this also proves the figures draw without any."""
    directory = synthetic.write_run(tmp_path, duration_s=1.0)
    (directory / "vehicle-4.tlog").write_bytes(b"")
    run = load_run(directory, RunSpec(obstacles=OBSTACLES, obstacle_margin_m=1.0))
    assert [p.name for p in render_figures(run)] == [
        "trajectories_3d.png",
        "formation_errors.png",
        "top_view.png",
        "team_errors.png",
    ]


def test_a_run_without_any_position_draws_nothing(tmp_path: Path) -> None:
    for sysid in (1, 2):
        (tmp_path / f"vehicle-{sysid}.tlog").write_bytes(b"")
    assert render_figures(load_run(tmp_path, RunSpec(obstacles=OBSTACLES, obstacle_margin_m=1.0))) == []

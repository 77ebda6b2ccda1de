"""The paper-style figures of a run, drawn from its logged telemetry with matplotlib's Agg backend.

Figures (PNG, 100 dpi, written into the run directory):

* ``trajectories_3d.png``: every vehicle's 3-D path (ENU), start and end marked.
* ``formation_errors.png``: each follower's formation error on x, y, z and its norm against time,
  with the 0.1 m convergence threshold, gust windows (shaded), formation switches (dotted) and
  the start of landing (dash-dot) marked.
* ``wind.png`` (when a vehicle reported wind): the air velocity each vehicle flew in, per axis.
* ``top_view.png`` (runs with obstacles), like the paper's figures 12/14/16: obstacles, their
  inflated safety margins, every vehicle's path, formation snapshots (each follower joined to its
  leader) and the points where the topology switched.
* ``team_errors.png`` (runs with obstacles or several epochs), like figures 13/15/17: the
  formation error norm of each follower, one panel per team.

Figures are built on :class:`matplotlib.figure.Figure` objects, never pyplot, so drawing holds no
global state and is safe beside other threads.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon as PolygonPatch

from gcs.core import metrics
from gcs.results.files import write_atomic
from gcs.results.report import LAND_PHASE, Run
from protocols.geometry import distance_to_obstacles
from protocols.world import Circle, Obstacle, Polygon, Segment

DPI = 100
SNAPSHOTS = 6
_AXES = ("x", "y", "z")
_OBSTACLE_COLOUR = "0.35"
_MARGIN_COLOUR = "tab:red"
_GRID_CELLS = 300


def _colour(row: int) -> tuple[float, float, float, float]:
    return mpl.colormaps["tab10"](row % 10)


def _figure(width_in: float, height_in: float) -> Figure:
    figure = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _legend(ax: Axes, loc: str) -> None:
    """A legend when something is labelled (matplotlib warns otherwise; our tests fail on warnings)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc=loc, fontsize="small")


def _save(figure: Figure, path: Path) -> Path:
    return write_atomic(path, lambda file: figure.savefig(file, format="png", dpi=DPI))


def _mark_events(ax: Axes, run: Run) -> None:
    """Shade gust windows, a dotted line at each formation switch, dash-dot where landing starts."""
    for start, end in run.disturbances_s():
        ax.axvspan(start, end, color="tab:orange", alpha=0.15, linewidth=0)
    for epoch in run.epochs[1:]:
        ax.axvline(epoch.t_s, color="0.5", linestyle=":", linewidth=1)
    land = run.phase_start_s(LAND_PHASE)
    if land is not None:
        ax.axvline(land, color="0.3", linestyle="-.", linewidth=1)


def plot_trajectories_3d(run: Run, track: metrics.SwarmTrack, path: Path) -> Path:
    """Every vehicle's path in 3-D (ENU metres)."""
    figure = _figure(8, 6)
    ax = figure.add_subplot(projection="3d")
    for row, sysid in enumerate(track.sysids):
        pos = track.pos_enu_m[row]
        pos = pos[np.isfinite(pos).all(axis=-1)]
        if not len(pos):
            continue
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=_colour(row), label=f"vehicle {sysid}")
        ax.scatter(*pos[0], color=_colour(row), marker="o")
        ax.scatter(*pos[-1], color=_colour(row), marker="x")
    if run.spec.goal_enu_m is not None:
        ax.scatter(*run.spec.goal_enu_m, color="k", marker="*", s=80, label="goal")
    finite = track.pos_enu_m[np.isfinite(track.pos_enu_m).all(axis=-1)]
    if len(finite):
        ax.set_box_aspect(np.maximum(np.ptp(finite, axis=0), 1.0))  # metres look alike on every axis
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    ax.set_title("Trajectories")
    _legend(ax, "upper left")
    return _save(figure, path)


def plot_formation_errors(run: Run, errors: metrics.FormationErrors, path: Path) -> Path:
    """Each follower's formation error per axis and in norm against time."""
    figure = _figure(9, 8)
    axes = figure.subplots(4, 1, sharex=True)
    followers = [row for row in range(len(errors.sysids)) if np.isfinite(errors.error_enu_m[row]).any()]
    for row in followers:
        label = f"vehicle {errors.sysids[row]}"
        for axis in range(3):
            axes[axis].plot(errors.t_s, errors.error_enu_m[row, :, axis], color=_colour(row), label=label)
        axes[3].plot(errors.t_s, errors.norm_m[row], color=_colour(row), label=label)
    for axis, ax in enumerate(axes):
        _mark_events(ax, run)
        ax.set_ylabel(f"e{_AXES[axis]} (m)" if axis < 3 else "‖e‖ (m)")
        ax.grid(True, alpha=0.3)
    axes[3].axhline(metrics.CONVERGENCE_THRESHOLD_M, color="k", linestyle="--", linewidth=1, label="0.1 m")
    axes[3].set_xlabel("time (s)")
    axes[0].set_title("Formation errors")
    _legend(axes[0], "upper right")
    return _save(figure, path)


def plot_wind(run: Run, path: Path) -> Path:
    """The wind each vehicle reported (ENU air velocity, m/s) against time."""
    figure = _figure(9, 6)
    axes = figure.subplots(3, 1, sharex=True)
    for row, sysid in enumerate(run.sysids):
        vehicle = run.vehicles[sysid]
        for axis in range(3):
            axes[axis].plot(
                vehicle.wind_t_s, vehicle.wind_enu_mps[:, axis], color=_colour(row), label=f"vehicle {sysid}"
            )
    for axis, ax in enumerate(axes):
        _mark_events(ax, run)
        ax.set_ylabel(f"wind {_AXES[axis]} (m/s)")
        ax.grid(True, alpha=0.3)
    axes[2].set_xlabel("time (s)")
    axes[0].set_title("Wind")
    _legend(axes[0], "upper right")
    return _save(figure, path)


def _stadium(start: np.ndarray, end: np.ndarray, half_width_m: float, points: int = 24) -> np.ndarray:
    """Outline of the points within ``half_width_m`` of the segment: two half circles joined."""
    heading = np.arctan2(*(end - start)[::-1])
    arc = np.linspace(-np.pi / 2, np.pi / 2, points)
    cap_end = end + half_width_m * np.column_stack([np.cos(heading + arc), np.sin(heading + arc)])
    cap_start = start + half_width_m * np.column_stack(
        [np.cos(heading + np.pi + arc), np.sin(heading + np.pi + arc)]
    )
    return np.concatenate([cap_end, cap_start])


def _draw_obstacle(ax: Axes, obstacle: Obstacle, *, unmapped: bool = False) -> None:
    """An obstacle in grey; one that was not on the map hatched (the swarm found it in flight)."""
    style = (
        {"facecolor": "none", "edgecolor": _OBSTACLE_COLOUR, "hatch": "//"}
        if unmapped
        else {"color": _OBSTACLE_COLOUR}
    )
    if isinstance(obstacle, Circle):
        ax.add_patch(CirclePatch(obstacle.center_m, obstacle.radius_m, **style))
    elif isinstance(obstacle, Segment) and obstacle.thickness_m > 0.0:
        outline = _stadium(np.asarray(obstacle.start_m), np.asarray(obstacle.end_m), obstacle.thickness_m / 2)
        ax.add_patch(PolygonPatch(outline, closed=True, **style))
    elif isinstance(obstacle, Segment):
        (x0, y0), (x1, y1) = obstacle.start_m, obstacle.end_m
        ax.plot([x0, x1], [y0, y1], color=_OBSTACLE_COLOUR, linewidth=2, linestyle=":" if unmapped else "-")
    elif isinstance(obstacle, Polygon):
        ax.add_patch(PolygonPatch(obstacle.vertices_m, closed=True, **style))


def _draw_margins(ax: Axes, obstacles: Sequence[Obstacle], margin_m: float, bounds: np.ndarray) -> None:
    """The inflated obstacles as the clearance = margin contour (exact for every obstacle kind)."""
    (x0, y0), (x1, y1) = bounds
    xs, ys = np.linspace(x0, x1, _GRID_CELLS), np.linspace(y0, y1, _GRID_CELLS)
    gx, gy = np.meshgrid(xs, ys)
    clearance = distance_to_obstacles(np.column_stack([gx.ravel(), gy.ravel()]), list(obstacles))
    if clearance.min() < margin_m < clearance.max():  # else no contour to draw (obstacle below a cell)
        ax.contour(
            gx, gy, clearance.reshape(gx.shape), levels=[margin_m], colors=_MARGIN_COLOUR, linestyles="--"
        )


def _plot_bounds(run: Run, track: metrics.SwarmTrack) -> np.ndarray:
    points = [track.pos_enu_m[..., :2].reshape(-1, 2)]
    for obstacle in run.spec.obstacles:
        if isinstance(obstacle, Circle):
            c, r = np.asarray(obstacle.center_m), obstacle.radius_m
            points.append(np.array([c - r, c + r]))
        elif isinstance(obstacle, Segment):
            points.append(np.array([obstacle.start_m, obstacle.end_m]))
        else:
            points.append(np.asarray(obstacle.vertices_m))
    if run.spec.goal_enu_m is not None:
        points.append(np.asarray([run.spec.goal_enu_m[:2]]))
    stacked = np.concatenate(points)
    stacked = stacked[np.isfinite(stacked).all(axis=-1)]
    pad = 2.0 + (run.spec.obstacle_margin_m or 0.0)
    return np.array([stacked.min(axis=0) - pad, stacked.max(axis=0) + pad])


def _snapshot_times(run: Run, track: metrics.SwarmTrack) -> list[float]:
    end = run.flight_end_s(track)
    start = run.epochs[0].t_s if run.epochs else float(track.t_s[0])
    return [float(t) for t in np.linspace(start, end, SNAPSHOTS)]


def _draw_snapshot(ax: Axes, run: Run, track: metrics.SwarmTrack, t_s: float) -> None:
    k = int(np.clip(np.searchsorted(track.t_s, t_s), 0, track.t_s.size - 1))
    index = metrics.epoch_index_at(run.epochs, track.t_s[k : k + 1])[0]
    pos = track.pos_enu_m[:, k, :2]
    if index >= 0:
        epoch = run.epochs[index]
        for sysid in track.sysids:
            leader = epoch.leader_of(sysid)
            if leader is not None and leader in track.sysids:
                a, b = pos[track.row(sysid)], pos[track.row(leader)]
                ax.plot([a[0], b[0]], [a[1], b[1]], color="0.2", linewidth=0.8)
    for row in range(len(track.sysids)):
        ax.scatter(*pos[row], color=_colour(row), s=18, zorder=3, edgecolors="k", linewidths=0.5)


def plot_top_view(run: Run, track: metrics.SwarmTrack, path: Path) -> Path:
    """Top view like the paper's figures 12/14/16."""
    figure = _figure(8, 8)
    ax = figure.add_subplot()
    bounds = _plot_bounds(run, track)
    unmapped_from = run.spec.unmapped_from if run.spec.unmapped_from is not None else len(run.spec.obstacles)
    for k, obstacle in enumerate(run.spec.obstacles):
        _draw_obstacle(ax, obstacle, unmapped=k >= unmapped_from)
    if run.spec.obstacle_margin_m:
        _draw_margins(ax, run.spec.obstacles, run.spec.obstacle_margin_m, bounds)
    for row, sysid in enumerate(track.sysids):
        ax.plot(
            track.pos_enu_m[row, :, 0],
            track.pos_enu_m[row, :, 1],
            color=_colour(row),
            label=f"vehicle {sysid}",
        )
    for t_s in _snapshot_times(run, track):
        _draw_snapshot(ax, run, track, t_s)
    for epoch in run.epochs[1:]:
        k = int(np.clip(np.searchsorted(track.t_s, epoch.t_s), 0, track.t_s.size - 1))
        pos = track.pos_enu_m[:, k, :2]
        ax.scatter(pos[:, 0], pos[:, 1], marker="*", s=120, color="gold", edgecolors="k", zorder=4)
        finite = pos[np.isfinite(pos).all(axis=-1)]
        if not len(finite):
            continue
        centre = finite.mean(axis=0)
        ax.annotate(
            f"→ {epoch.formation}", centre, textcoords="offset points", xytext=(8, 8), fontsize="small"
        )
    if run.spec.goal_enu_m is not None:
        ax.scatter(*run.spec.goal_enu_m[:2], color="k", marker="*", s=100, label="goal")
    ax.set_xlim(bounds[0, 0], bounds[1, 0])
    ax.set_ylim(bounds[0, 1], bounds[1, 1])
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title("Top view: paths, formation snapshots, switches (★)")
    ax.grid(True, alpha=0.3)
    _legend(ax, "best")
    return _save(figure, path)


def plot_team_errors(run: Run, errors: metrics.FormationErrors, path: Path) -> Path:
    """Formation error norm of each follower, one panel per team (the team it is in at the time)."""
    teams = sorted({team for epoch in run.epochs for team in epoch.leader_of_team})
    figure = _figure(9, 2.5 * max(len(teams), 1) + 1)
    axes = np.atleast_1d(figure.subplots(max(len(teams), 1), 1, sharex=True, squeeze=False)[:, 0])
    norms = errors.norm_m
    team_at = np.full(norms.shape, -1)
    for k, epoch in enumerate(run.epochs):
        samples = errors.epoch_index == k
        for row, sysid in enumerate(errors.sysids):
            team_at[row, samples] = epoch.team_of.get(sysid, -1)
    for panel, team in enumerate(teams):
        ax = axes[panel]
        for row, sysid in enumerate(errors.sysids):
            values = np.where(team_at[row] == team, norms[row], np.nan)
            if np.isfinite(values).any():
                ax.plot(errors.t_s, values, color=_colour(row), label=f"vehicle {sysid}")
        _mark_events(ax, run)
        ax.axhline(metrics.CONVERGENCE_THRESHOLD_M, color="k", linestyle="--", linewidth=1)
        ax.set_ylabel(f"team {team}\n‖e‖ (m)")
        ax.grid(True, alpha=0.3)
        _legend(ax, "upper right")
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("Formation errors per team")
    return _save(figure, path)


def render_figures(run: Run, out_dir: Path | None = None) -> list[Path]:
    """Draw every figure that applies to the run into ``out_dir`` (the run directory by default).

    Returns the files written: none when no vehicle logged a position.
    """
    out = Path(out_dir) if out_dir is not None else run.directory
    out.mkdir(parents=True, exist_ok=True)
    track = run.track()
    if track.t_s.size == 0:
        return []  # no vehicle reported a position: nothing to draw
    errors = metrics.formation_errors(track, run.epochs, run.spec.rotate_with_heading)
    written = [
        plot_trajectories_3d(run, track, out / "trajectories_3d.png"),
        plot_formation_errors(run, errors, out / "formation_errors.png"),
    ]
    if any(np.any(v.wind_enu_mps != 0.0) for v in run.vehicles.values()):
        written.append(plot_wind(run, out / "wind.png"))
    if run.spec.obstacles:
        written.append(plot_top_view(run, track, out / "top_view.png"))
    if run.spec.obstacles or len(run.epochs) > 1:
        written.append(plot_team_errors(run, errors, out / "team_errors.png"))
    return written

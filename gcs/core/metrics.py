"""The mission metrics of DESIGN.md, computed from logged telemetry as plain arrays (pure numpy).

Everything here takes what the vehicles reported (positions, yaw, motor outputs) resampled on one
time grid, and the formation epochs the supervisor announced; nothing takes a controller's belief.
Times are seconds of the run's one clock (the vehicles' shared ``time_boot_ms / 1000`` in lockstep,
else the GCS's swarm clock: ``gcs.results.placement``), positions ENU metres in the mission frame,
angles the paper's (ψ = 0 faces east), radians.

Definitions:

* Formation error of follower ``i`` at time ``t``, in the epoch active at ``t`` (the last epoch
  with ``t_s <= t``): ``eᵢ = (pᵢ − p_L) − R(ψ_L) dᵢ``, with ``L`` the leader of ``i``'s team,
  ``dᵢ`` its slot offset in that epoch and ``R(ψ_L)`` the rotation about z by the leader's yaw when
  offsets rotate with heading (else the identity). Team leaders have no formation error.
* Convergence: within an epoch segment, the first sample time from which the largest follower
  error stays below the threshold (0.1 m) for :data:`CONVERGENCE_HOLD_S` (or to the segment's end,
  if sooner). The convergence time is that time minus the epoch start. ``None`` when the errors
  never stay below the threshold that long. A later excursion (a gust, a corner) does not move the
  convergence time (one late excursion used to put it at 87.9 s): it shows in the steady peak.
* Steady-state RMS and peak: over all followers and samples from convergence to the segment's
  end; for a segment that never converged, over its second half once its transition is over
  (:func:`steady_window`), so that a formation that never met the threshold still gets its figures.
* Disturbance window ``[t0, t1]``: the peak error from ``t0`` until recovery (or the window's end
  if it never recovers), and the recovery time: when, after ``t1``, the largest error is back
  below the threshold for good, minus ``t1`` (0 if it never left).
* Energy: ``∫ u1 dt`` with ``u1 = kT Σ ωk² = (T_max/4) Σ (ωk/ω_max)²``, in newton-seconds, since
  the maximum collective thrust is ``T_max = 4 kT ω_max²``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.core.planner_config import PlannerConfig
from protocols.geometry import distance_to_obstacles, point_segment_distance
from protocols.world import Obstacle

FloatArray = NDArray[np.float64]

CONVERGENCE_THRESHOLD_M = 0.1
CONVERGENCE_HOLD_S = 2.0
"""How long the error must stay below the threshold to count as converged, seconds: long against a
control loop's ringing (about 1 s at the default gains), short against an epoch."""


@dataclass(frozen=True)
class Epoch:
    """A formation epoch as announced: from ``t_s`` on, every vehicle flies these slots.

    Attributes:
        t_s: time the epoch takes effect, seconds of the run's clock.
        epoch: its number (increasing).
        formation: the formation's name.
        offsets_enu_m: slot offset of each vehicle from its team leader, formation frame, metres.
        team_of: team number of each vehicle.
        leader_of_team: leader system id of each team.
        cause: why the supervisor switched (free text, e.g. "start", "gap", "clear").
        offsets_track: for slots that move after the epoch has formed (a team riding its
            leader's path, or following it in single file): sample times (T,) in seconds and each
            vehicle's offset at them (T, 3), linearly interpolated between samples and held at
            ``offsets_enu_m`` before the first; None when the slots are fixed.
        settled_s: when its transition is over (an obstacle plan's, clocked by the leader's
            travel), seconds; None: the planner's transition time after ``t_s``.
    """

    t_s: float
    epoch: int
    formation: str
    offsets_enu_m: Mapping[int, tuple[float, float, float]]
    team_of: Mapping[int, int]
    leader_of_team: Mapping[int, int]
    cause: str = ""
    offsets_track: tuple[FloatArray, Mapping[int, FloatArray]] | None = None
    settled_s: float | None = None

    def offsets_at(self, sysid: int, t_s: FloatArray) -> FloatArray:
        """The slot offset of ``sysid`` at times ``t_s``, (len(t_s), 3), formation frame, metres."""
        fixed = np.asarray(self.offsets_enu_m[sysid], dtype=float)
        if self.offsets_track is None or sysid not in self.offsets_track[1]:
            return np.repeat(fixed[None, :], len(t_s), axis=0)
        times, values = self.offsets_track[0], np.asarray(self.offsets_track[1][sysid], dtype=float)
        t_s = np.asarray(t_s, dtype=float)
        moving = np.stack([np.interp(t_s, times, values[:, axis]) for axis in range(3)], axis=-1)
        # Before the track (it starts once the transition is over, possibly after the epoch has
        # ended) the slots are the epoch's own offsets, not the track's first sample.
        return np.where((t_s < times[0])[:, None], fixed[None, :], moving)

    def leader_of(self, sysid: int) -> int | None:
        """The leader ``sysid`` follows in this epoch, or None if it leads or is not in the epoch."""
        team = self.team_of.get(sysid)
        leader = self.leader_of_team.get(team) if team is not None else None
        return None if leader is None or leader == sysid else leader


@dataclass(frozen=True)
class SwarmTrack:
    """Every vehicle's logged position and yaw on one time grid (NaN where a vehicle has no data).

    Attributes:
        t_s: the grid, strictly increasing, shape (K,).
        sysids: vehicle system ids, in row order.
        pos_enu_m: positions, (N, K, 3).
        yaw_rad: paper yaw ψ, (N, K).
    """

    t_s: FloatArray
    sysids: tuple[int, ...]
    pos_enu_m: FloatArray
    yaw_rad: FloatArray

    def row(self, sysid: int) -> int:
        """Row index of vehicle ``sysid``."""
        return self.sysids.index(sysid)

    def between(self, start_s: float, end_s: float) -> SwarmTrack:
        """The samples with ``start_s <= t < end_s``."""
        keep = (self.t_s >= start_s) & (self.t_s < end_s)
        return SwarmTrack(self.t_s[keep], self.sysids, self.pos_enu_m[:, keep], self.yaw_rad[:, keep])


@dataclass(frozen=True)
class FormationErrors:
    """Formation error vectors of every vehicle on the track's grid.

    Attributes:
        t_s: the grid, (K,).
        sysids: vehicles in row order.
        error_enu_m: ``eᵢ`` per vehicle and sample, (N, K, 3); NaN where the vehicle leads its team,
            is outside every epoch, or has no data.
        epoch_index: index into the epoch list active at each sample, (K,); −1 before the first.
    """

    t_s: FloatArray
    sysids: tuple[int, ...]
    error_enu_m: FloatArray
    epoch_index: NDArray[np.int64]

    @property
    def norm_m(self) -> FloatArray:
        """Error magnitudes, (N, K)."""
        return np.linalg.norm(self.error_enu_m, axis=-1)

    def worst_m(self) -> FloatArray:
        """Largest follower error at each sample, (K,); NaN where no follower has an error."""
        norms = self.norm_m
        finite = np.isfinite(norms)
        worst = np.where(finite, norms, -np.inf).max(axis=0, initial=-np.inf)
        return np.where(finite.any(axis=0), worst, np.nan)


@dataclass(frozen=True)
class SteadyState:
    """Formation error statistics over followers and samples once formed (metres)."""

    rms_m: float
    rms_axis_m: tuple[float, float, float]
    peak_m: float


@dataclass(frozen=True)
class Convergence:
    """How one stretch of flight settled (see the module docstring); None where it never did."""

    converged_at_s: float | None
    convergence_time_s: float | None
    steady: SteadyState | None


@dataclass(frozen=True)
class DisturbanceResponse:
    """Peak formation error during and after a disturbance window, and the recovery time."""

    start_s: float
    end_s: float
    peak_m: float | None
    peak_t_s: float | None
    peak_axis_m: tuple[float, float, float] | None
    recovery_time_s: float | None


@dataclass(frozen=True)
class Closest:
    """A minimum distance, when it happened and between whom (``b`` is an obstacle index for clearances)."""

    distance_m: float
    t_s: float
    a: int
    b: int


def merged_windows(windows: Sequence[tuple[float, float]]) -> tuple[tuple[float, float], ...]:
    """Time windows with the overlapping or touching ones merged, in time order."""
    merged: list[tuple[float, float]] = []
    for start, end in sorted(windows):
        if merged and start <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], end))
        else:
            merged.append((start, end))
    return tuple(merged)


def max_between(t_s: FloatArray, values: FloatArray, start_s: float, end_s: float) -> float | None:
    """Largest defined value with ``start_s <= t <= end_s``, or None."""
    span = np.asarray(values)[(t_s >= start_s) & (t_s <= end_s)]
    return float(np.nanmax(span)) if np.isfinite(span).any() else None


def interpolate_track(
    grid_s: FloatArray,
    sysids: Sequence[int],
    *,
    times_s: Sequence[FloatArray],
    positions_enu_m: Sequence[FloatArray],
    yaw_times_s: Sequence[FloatArray],
    yaws_rad: Sequence[FloatArray],
) -> SwarmTrack:
    """Resample every vehicle onto ``grid_s`` by linear interpolation (yaw unwrapped first).

    Samples outside a vehicle's own time span are NaN, so a vehicle that appears late or is lost
    drops out of the metrics instead of being extrapolated. In lockstep every vehicle reports at
    the grid's times and the resampling is exact.
    """
    grid = np.asarray(grid_s, dtype=float)
    pos = np.full((len(sysids), grid.size, 3), np.nan)
    yaw = np.full((len(sysids), grid.size), np.nan)
    for row, (t, p, ty, y) in enumerate(zip(times_s, positions_enu_m, yaw_times_s, yaws_rad, strict=True)):
        if len(t):
            inside = (grid >= t[0]) & (grid <= t[-1])
            for axis in range(3):
                pos[row, inside, axis] = np.interp(grid[inside], t, p[:, axis])
        if len(ty):
            inside = (grid >= ty[0]) & (grid <= ty[-1])
            yaw[row, inside] = np.interp(grid[inside], ty, np.unwrap(y))
    return SwarmTrack(grid, tuple(sysids), pos, yaw)


def epoch_index_at(epochs: Sequence[Epoch], t_s: FloatArray) -> NDArray[np.int64]:
    """Index of the epoch active at each time (−1 before the first); epochs sorted by ``t_s``."""
    starts = np.array([e.t_s for e in epochs], dtype=float)
    return np.searchsorted(starts, np.asarray(t_s, dtype=float), side="right").astype(np.int64) - 1


def rotation_z(yaw_rad: FloatArray) -> FloatArray:
    """Rotation matrices about z by ``yaw_rad``, shape (..., 3, 3)."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    zero, one = np.zeros_like(c), np.ones_like(c)
    return np.stack(
        [np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], -2
    )


def formation_errors(
    track: SwarmTrack, epochs: Sequence[Epoch], rotate_with_heading: bool
) -> FormationErrors:
    """Formation error vectors ``(pᵢ − p_L) − R(ψ_L) dᵢ`` of every follower against its current slot.

    Args:
        track: logged positions and yaw.
        epochs: the formation epochs, sorted by time.
        rotate_with_heading: rotate fixed offsets by the leader's yaw (Eq. 25) or keep them in ENU;
            an epoch's slot track is used as it is.
    """
    index = epoch_index_at(epochs, track.t_s)
    error = np.full(track.pos_enu_m.shape, np.nan)
    for k, epoch in enumerate(epochs):
        samples = index == k
        if not samples.any():
            continue
        for sysid in track.sysids:
            leader = epoch.leader_of(sysid)
            if leader is None or leader not in track.sysids or sysid not in epoch.offsets_enu_m:
                continue
            row, lead = track.row(sysid), track.row(leader)
            offset = epoch.offsets_at(sysid, track.t_s[samples])
            # A slot track is in the mission frame already (an obstacle plan's, or a formation the
            # program turns with the path): only fixed formation-frame offsets turn with the yaw.
            slot = (
                np.einsum("kij,kj->ki", rotation_z(track.yaw_rad[lead, samples]), offset)
                if rotate_with_heading and epoch.offsets_track is None
                else offset
            )
            error[row, samples] = track.pos_enu_m[row, samples] - track.pos_enu_m[lead, samples] - slot
    return FormationErrors(track.t_s, track.sysids, error, index)


def _settled_from(
    t_s: FloatArray, worst_m: FloatArray, threshold_m: float, hold_s: float = CONVERGENCE_HOLD_S
) -> float | None:
    """First defined sample from which ``worst_m`` stays below the threshold for ``hold_s`` (or to
    the last sample, if sooner); NaN samples are ignored."""
    defined = np.flatnonzero(np.isfinite(worst_m))
    if defined.size == 0:
        return None
    times, below = t_s[defined], worst_m[defined] < threshold_m
    above = np.flatnonzero(~below)
    following = np.searchsorted(above, np.arange(len(times)))  # into ``above``: the next one at or after
    none_after = following == len(above)
    until = np.where(
        none_after, np.inf, times[above[np.minimum(following, len(above) - 1)]] if len(above) else 0.0
    )
    held = below & (none_after | (until - times >= hold_s - 1e-9))
    first = np.flatnonzero(held)
    return float(times[first[0]]) if first.size else None


def steady_window(
    start_s: float, end_s: float, converged_at_s: float | None, settled_s: float | None = None
) -> tuple[float, float]:
    """The ``[from, end)`` span whose errors are the steady figures: from convergence, or, for a
    segment that never converged, its second half once the segment's transition is over (the slots
    move for the planner's transition time after a switch: an 8 s epoch's second half began 1 s
    before its slots settled and was judged 5.5 m off while it flew 0.1 m from them), or its
    second half alone when the segment is no longer than its transition. ``settled_s``: when the
    transition is over (None: the planner's transition time after the start)."""
    if converged_at_s is not None:
        return (converged_at_s, end_s)
    settled = transition_end_s(start_s, settled_s)
    half_s = 0.5 * (start_s + end_s)
    return (max(half_s, settled) if settled < end_s else half_s, end_s)


def transition_end_s(start_s: float, settled_s: float | None) -> float:
    """When a segment's transition is over: its recorded ``settled_s``, else the planner's
    transition time after its start (the one rule for the steady figures and the verdict)."""
    return start_s + PlannerConfig.transition_time_s if settled_s is None else settled_s


def steady_state(errors: FormationErrors, windows: Sequence[tuple[float, float]]) -> SteadyState | None:
    """Error statistics pooled over every follower and every sample in the ``[start, end)`` windows."""
    mask = np.zeros(errors.t_s.shape, dtype=bool)
    for start, end in windows:
        mask |= (errors.t_s >= start) & (errors.t_s < end)
    values = errors.error_enu_m[:, mask].reshape(-1, 3)
    values = values[np.isfinite(values).all(axis=-1)]
    if values.size == 0:
        return None
    rms_axis = np.sqrt(np.mean(values**2, axis=0))
    return SteadyState(
        rms_m=float(np.sqrt(np.mean(np.sum(values**2, axis=-1)))),
        rms_axis_m=(float(rms_axis[0]), float(rms_axis[1]), float(rms_axis[2])),
        peak_m=float(np.max(np.linalg.norm(values, axis=-1))),
    )


def convergence(
    errors: FormationErrors,
    start_s: float,
    end_s: float,
    threshold_m: float = CONVERGENCE_THRESHOLD_M,
    *,
    search_from_s: float | None = None,
    settled_s: float | None = None,
) -> Convergence:
    """Convergence time and steady-state error of the followers over ``[start_s, end_s)``.

    Args:
        search_from_s: settling is searched from here on (default ``start_s``): e.g. the lift-off,
            since vehicles standing on their slots on the ground have not formed a flying formation.
            The convergence time is still counted from ``start_s``.
        settled_s: when the segment's transition is over (see :func:`steady_window`).

    ``steady`` is over :func:`steady_window`: from convergence, else the segment's second half.
    """
    lo = start_s if search_from_s is None else max(start_s, search_from_s)
    window = (errors.t_s >= lo) & (errors.t_s < end_s)
    settled = _settled_from(errors.t_s[window], errors.worst_m()[window], threshold_m)
    steady = steady_state(errors, [steady_window(start_s, end_s, settled, settled_s)])
    return Convergence(settled, None if settled is None else settled - start_s, steady)


@dataclass(frozen=True)
class Worst:
    """The largest follower error over a span: how large, when, and whose."""

    error_m: float
    t_s: float
    sysid: int


def worst_between(errors: FormationErrors, start_s: float, end_s: float) -> Worst | None:
    """The largest follower error with ``start_s <= t < end_s``, or None when none is defined."""
    span = np.flatnonzero((errors.t_s >= start_s) & (errors.t_s < end_s))
    norms = errors.norm_m[:, span]
    if not np.isfinite(norms).any():
        return None
    row, col = np.unravel_index(np.nanargmax(norms), norms.shape)
    return Worst(float(norms[row, col]), float(errors.t_s[span[col]]), errors.sysids[row])


@dataclass(frozen=True)
class Breach:
    """A stretch of time over which a limit was broken: who, from when to when, and the worst of it.

    Attributes:
        a: the vehicle (the first of the pair for a separation).
        b: the other vehicle of the pair, or the obstacle's index for a clearance.
        start_s: first sample below the limit.
        end_s: last sample below the limit.
        least_m: the least distance (clearance) over the stretch, metres.
        t_s: when it was least.
    """

    a: int
    b: int
    start_s: float
    end_s: float
    least_m: float
    t_s: float


def _breaches(t_s: FloatArray, values: FloatArray, limit: float, a: int, b: int) -> list[Breach]:
    """Every stretch of consecutive defined samples with ``values < limit``."""
    below = np.isfinite(values) & (values < limit)
    if not below.any():
        return []
    edges = np.diff(np.concatenate([[0], below.astype(np.int8), [0]]))
    result = []
    for first, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        k = first + int(np.argmin(values[first:stop]))
        result.append(Breach(a, b, float(t_s[first]), float(t_s[stop - 1]), float(values[k]), float(t_s[k])))
    return result


def separation_breaches(track: SwarmTrack, minimum_m: float) -> list[Breach]:
    """Every stretch over which two vehicles were closer than ``minimum_m``, pair by pair, in time order."""
    found: list[Breach] = []
    for i in range(len(track.sysids) - 1):
        gaps = np.linalg.norm(track.pos_enu_m[i + 1 :] - track.pos_enu_m[i], axis=-1)
        for j in range(gaps.shape[0]):
            found.extend(_breaches(track.t_s, gaps[j], minimum_m, track.sysids[i], track.sysids[i + 1 + j]))
    return sorted(found, key=lambda b: (b.start_s, b.a, b.b))


def clearance_breaches(track: SwarmTrack, obstacles: Sequence[Obstacle], margin_m: float) -> list[Breach]:
    """Every stretch over which a vehicle centre came within ``margin_m`` of an obstacle (3-D), by time."""
    found: list[Breach] = []
    for row, sysid in enumerate(track.sysids):
        points = track.pos_enu_m[row]
        finite = np.isfinite(points).all(axis=-1)
        for k, obstacle in enumerate(obstacles):
            clearance = np.full(len(points), np.nan)
            if finite.any():
                clearance[finite] = distance_to_obstacles(points[finite], [obstacle])
            found.extend(_breaches(track.t_s, clearance, margin_m, sysid, k))
    return sorted(found, key=lambda b: (b.start_s, b.a, b.b))


def disturbance_response(
    errors: FormationErrors,
    start_s: float,
    end_s: float,
    window_end_s: float,
    threshold_m: float = CONVERGENCE_THRESHOLD_M,
) -> DisturbanceResponse:
    """Peak error from a disturbance's start until recovery, and the recovery time after its end.

    Args:
        errors: formation errors.
        start_s: the disturbance starts.
        end_s: the disturbance ends.
        window_end_s: the end of the flight being judged (e.g. the landing), bounding the search.
        threshold_m: the error that counts as recovered.
    """
    after = (errors.t_s >= end_s) & (errors.t_s < window_end_s)
    settled = _settled_from(errors.t_s[after], errors.worst_m()[after], threshold_m)
    recovery = None if settled is None else max(0.0, settled - end_s)
    until = window_end_s if settled is None else max(settled, end_s)
    span = (errors.t_s >= start_s) & (errors.t_s <= until)
    vectors = errors.error_enu_m[:, span]
    norms = np.linalg.norm(vectors, axis=-1)
    if not np.isfinite(norms).any():
        return DisturbanceResponse(start_s, end_s, None, None, None, recovery)
    row, col = np.unravel_index(np.nanargmax(norms), norms.shape)
    peak_axis = np.nanmax(np.abs(vectors), axis=(0, 1))
    return DisturbanceResponse(
        start_s=start_s,
        end_s=end_s,
        peak_m=float(norms[row, col]),
        peak_t_s=float(errors.t_s[span][col]),
        peak_axis_m=(float(peak_axis[0]), float(peak_axis[1]), float(peak_axis[2])),
        recovery_time_s=recovery,
    )


def min_vehicle_distance(track: SwarmTrack) -> Closest | None:
    """Closest approach between any two vehicles over the track (None for fewer than two vehicles)."""
    best: Closest | None = None
    for i in range(len(track.sysids) - 1):
        gaps = np.linalg.norm(track.pos_enu_m[i + 1 :] - track.pos_enu_m[i], axis=-1)
        if not np.isfinite(gaps).any():
            continue
        j, k = np.unravel_index(np.nanargmin(gaps), gaps.shape)
        if best is None or gaps[j, k] < best.distance_m:
            best = Closest(float(gaps[j, k]), float(track.t_s[k]), track.sysids[i], track.sysids[i + 1 + j])
    return best


def min_obstacle_clearance(track: SwarmTrack, obstacles: Sequence[Obstacle]) -> Closest | None:
    """Smallest signed clearance of any vehicle centre from any obstacle's surface (3-D prisms).

    ``b`` of the result is the obstacle's index in ``obstacles``; None when there are no obstacles
    or no samples.
    """
    points = track.pos_enu_m.reshape(-1, 3)
    valid = np.flatnonzero(np.isfinite(points).all(axis=-1))
    if not obstacles or valid.size == 0:
        return None
    clearance = np.stack([distance_to_obstacles(points[valid], [o]) for o in obstacles], axis=1)
    flat, index = np.unravel_index(np.argmin(clearance), clearance.shape)
    row, k = np.unravel_index(valid[flat], track.pos_enu_m.shape[:2])
    return Closest(float(clearance[flat, index]), float(track.t_s[k]), track.sysids[row], int(index))


def path_deviation_m(points_enu_m: FloatArray, path_enu_m: FloatArray) -> FloatArray:
    """Distance of each point (K, 3) from the polyline through ``path_enu_m`` (V, 3): the cross-track error.

    Being time-free, it judges where a vehicle flew against where its path runs, whatever its
    progress along it; NaN points give NaN.
    """
    points = np.asarray(points_enu_m, dtype=float)
    path = np.asarray(path_enu_m, dtype=float).reshape(-1, 3)
    starts, ends = (path[:-1], path[1:]) if len(path) > 1 else (path, path)
    distance = np.full(points.shape[0], np.nan)
    finite = np.isfinite(points).all(axis=-1)
    distance[finite] = point_segment_distance(points[finite], starts, ends).min(axis=1)
    return distance


def thrust_impulse_n_s(t_s: FloatArray, motor_fraction: FloatArray, max_thrust_n: float) -> float:
    """``∫ u1 dt`` (N·s) from rotor speeds as fractions of ω_max, by the trapezoid rule."""
    if len(t_s) < 2:
        return 0.0
    u1 = 0.25 * max_thrust_n * np.sum(np.asarray(motor_fraction, dtype=float) ** 2, axis=-1)
    return float(np.trapezoid(u1, np.asarray(t_s, dtype=float)))


def position_at(track: SwarmTrack, sysid: int, t_s: float) -> FloatArray | None:
    """The last defined position of ``sysid`` at or before ``t_s``, or None."""
    row = track.row(sysid)
    defined = np.isfinite(track.pos_enu_m[row]).all(axis=-1) & (track.t_s <= t_s)
    if not defined.any():
        return None
    return track.pos_enu_m[row, np.flatnonzero(defined)[-1]]

"""Each vehicle's telemetry placed on the run's one clock and in the mission frame, as ``run.json`` says.

What a tlog holds is each vehicle's own view: its clock, its local frame. The metrics compare
vehicles with one another and with the epochs' times, so they need one clock and one frame for
all; where these come from is what ``run.json`` tells (:mod:`gcs.results.run_info`):

* ``clock="vehicle"``: the vehicles' clocks are the run's (the built-in SITL in lockstep); times
  stay as logged.
* ``clock="gcs"``: every vehicle time (``time_boot_ms``, SERVO_OUTPUT_RAW's ``time_usec``, the
  stream times of untimed messages; all count from the autopilot's boot) goes through that
  vehicle's :class:`gcs.results.clock_fit.ClockMap`, fitted from its samples' record stamps minus
  ``tlog_minus_swarm_us``: seconds of the GCS's swarm clock, the clock of ``epochs.jsonl``.
* ``positions="local"``: LOCAL_POSITION_NED is the mission frame, as logged.
* ``positions="global"``: positions and velocities are GLOBAL_POSITION_INT's, in the mission's
  ENU frame about ``origin`` (:func:`protocols.frames.local_ned_from_geodetic`, pymap3d's exact
  ellipsoid), so that a vehicle's own EKF origin, wherever it was set, cannot move it.

A GCS whose clock or frame handling is wrong then shows it in the metrics instead of hiding it: the
logs are judged on what the autopilots measured, by clocks and frames the GCS did not compute.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcs.results.clock_fit import ClockMap, fit_clock_map
from gcs.results.run_info import RunInfo
from gcs.results.telemetry import FloatArray, StatusEvent, VehicleTelemetry
from protocols.errors import UserError
from protocols.frames import GeoPoint, local_ned_from_geodetic, ned_to_enu


def fit_vehicle_clock(
    telemetry: VehicleTelemetry, tlog_minus_swarm_us: int, source: Path, swarm_rate: float = 1.0
) -> ClockMap | None:
    """The map from the vehicle's clock to the swarm clock; None when the log has no timed sample.

    Raises:
        UserError: the log has timed samples but no record stamps (a damaged log), naming it.
    """
    if telemetry.clock_stamp_us.size == 0:
        if telemetry.t_s.size or telemetry.att_t_s.size or telemetry.global_t_s.size:
            raise UserError(
                f"{source}: the log is damaged, so its record stamps cannot be read and vehicle "
                f"{telemetry.sysid}'s clock cannot be placed on the GCS's (run.json clock: gcs)."
            )
        return None
    record_swarm_us = telemetry.clock_record_us - tlog_minus_swarm_us
    if swarm_rate != 1.0:
        record_swarm_us = np.round(record_swarm_us * swarm_rate).astype(record_swarm_us.dtype)
    return fit_clock_map(telemetry.clock_stamp_us, record_swarm_us)


def on_swarm_clock(telemetry: VehicleTelemetry, clock: ClockMap) -> VehicleTelemetry:
    """The telemetry with every vehicle time in seconds of the swarm clock (pure)."""

    def swarm_s(t_s: FloatArray) -> FloatArray:
        return clock.swarm_us(np.asarray(t_s) * 1e6) / 1e6

    return dataclasses.replace(
        telemetry,
        t_s=swarm_s(telemetry.t_s),
        att_t_s=swarm_s(telemetry.att_t_s),
        motor_t_s=swarm_s(telemetry.motor_t_s),
        wind_t_s=swarm_s(telemetry.wind_t_s),
        status_t_s=swarm_s(telemetry.status_t_s),
        landed_t_s=swarm_s(telemetry.landed_t_s),
        global_t_s=swarm_s(telemetry.global_t_s),
        events=tuple(
            StatusEvent(float(swarm_s(np.array(e.t_s))), e.severity, e.text) for e in telemetry.events
        ),
    )


def from_global_positions(telemetry: VehicleTelemetry, origin: GeoPoint) -> VehicleTelemetry:
    """The telemetry with GLOBAL_POSITION_INT's positions (ENU about ``origin``) and velocities as its
    position series (pure)."""
    pos_ned = (
        local_ned_from_geodetic(telemetry.geodetic, origin) if telemetry.geodetic.size else np.zeros((0, 3))
    )
    return dataclasses.replace(
        telemetry,
        t_s=telemetry.global_t_s,
        pos_enu_m=ned_to_enu(pos_ned),
        vel_enu_mps=telemetry.global_vel_enu_mps,
    )


def placed(
    telemetry: VehicleTelemetry, info: RunInfo, source: Path
) -> tuple[VehicleTelemetry, ClockMap | None]:
    """The telemetry on the run's clock and in the mission frame (module docstring), and the clock map
    used (None on the vehicles' shared clock, or for a log without timed samples).

    Args:
        telemetry: as :func:`gcs.results.telemetry.read_tlog` read it.
        info: the run's ``run.json``.
        source: the tlog, for error messages.
    """
    clock = None
    if info.clock == "gcs":
        assert info.tlog_minus_swarm_us is not None  # RunInfo guarantees it
        clock = fit_vehicle_clock(telemetry, info.tlog_minus_swarm_us, source, info.swarm_rate)
        if clock is not None:
            telemetry = on_swarm_clock(telemetry, clock)
    if info.positions == "global":
        assert info.origin is not None  # RunInfo guarantees it
        telemetry = from_global_positions(telemetry, info.origin)
    return telemetry, clock


def common_grid_s(times_s: Sequence[FloatArray], shared_clock: bool) -> FloatArray:
    """The time grid the vehicles are resampled on.

    On a shared clock, the union of their sample times: in lockstep every vehicle reports at the same
    steps and resampling is exact. On the swarm clock every vehicle's samples fall elsewhere, and a
    union would grow with the count of vehicles (64 vehicles at 50 Hz: a 3.2 kHz grid); a regular
    grid at the finest vehicle's median sample period over the whole span keeps it at their rate.
    """
    if shared_clock:
        return np.unique(np.concatenate([np.asarray(t, dtype=float) for t in times_s] or [np.zeros(0)]))
    periods = [float(np.median(np.diff(t))) for t in times_s if len(t) > 1]
    sampled = [t for t in times_s if len(t)]
    if not sampled:
        return np.zeros(0)
    start, end = min(float(t[0]) for t in sampled), max(float(t[-1]) for t in sampled)
    if not periods or end <= start:
        return np.array([start])
    period = min(periods)
    return start + period * np.arange(int(np.floor((end - start) / period)) + 1)

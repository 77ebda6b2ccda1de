"""Synthetic run directories for the results tests: real MAVLink tlogs of trajectories known exactly.

The swarm: leader 1 at ``(0, t·SPEED, ALT)``; followers 2..4 on diamond offsets with an error along
x that decays as ``E0 exp(−t/TAU)``, so the convergence time is ``TAU ln(E0 / 0.1)``. Messages are
packed with pymavlink and written through :class:`gcs.results.logs.TlogWriter` at 50 Hz, like the SITL.

By default a log is the built-in SITL's in lockstep: vehicle time is true time, LOCAL_POSITION_NED
the mission frame, record stamps the step time. :class:`RealAutopilot` makes it a real one's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs.results.logs import TlogWriter, tlog_path
from protocols.frames import GeoPoint, enu_to_ned, euler_ned_from_paper, geodetic_from_local_ned
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import PARAM_MAX_THRUST_N, CopterMode

RATE_HZ = 50
DURATION_S = 20.0
SPEED_MPS = 0.5
ALT_M = 5.0
E0_M = 1.0
TAU_S = 1.5
MAX_THRUST_N = 7.5
MOTOR_FRACTION = 0.5
OFFSETS = {2: (-2.0, -2.0, 0.0), 3: (0.0, -4.0, 0.0), 4: (2.0, -2.0, 0.0)}
EXPECTED_CONVERGENCE_S = TAU_S * math.log(E0_M / 0.1)

Trajectory = Callable[[int, float], np.ndarray]


@dataclass(frozen=True)
class RealAutopilot:
    """How a real autopilot's log differs from the built-in SITL's (true time ``t`` is the swarm clock).

    Attributes:
        boot_s: its ``time_boot`` at true time ``t`` (its own boot, phase and drift), seconds.
        record_us: the tlog record stamp of a sample it takes at ``t`` (arrival, on the GCS's clock).
        sample_time_s: when it takes the sample of each 20 ms step ``t`` (its scheduler's phase and
            jitter: a real autopilot's samples are not locked to the millisecond its stamps count).
        local_origin_enu_m: where its LOCAL_POSITION_NED's origin is in the mission frame.
        geodetic_origin: the mission frame's WGS84 origin: GLOBAL_POSITION_INT (10 Hz, true) about it.
    """

    boot_s: Callable[[float], float]
    record_us: Callable[[float], int]
    sample_time_s: Callable[[float], float] = float
    local_origin_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    geodetic_origin: GeoPoint | None = None


def leader_position(t_s: float) -> np.ndarray:
    """The leader's ENU position at ``t_s``."""
    return np.array([0.0, SPEED_MPS * t_s, ALT_M])


def follower_error(t_s: float) -> np.ndarray:
    """Every follower's formation error at ``t_s`` (x only)."""
    return np.array([E0_M * math.exp(-t_s / TAU_S), 0.0, 0.0])


def diamond(sysid: int, t_s: float) -> np.ndarray:
    """Position of ``sysid`` in the decaying diamond."""
    if sysid == 1:
        return leader_position(t_s)
    return leader_position(t_s) + np.asarray(OFFSETS[sysid]) + follower_error(t_s)


def epoch_record(time_us: int, epoch: int, formation: str, offsets: dict[int, tuple], cause: str) -> dict:
    """One epochs.jsonl epoch line: everyone in team 0 led by vehicle 1."""
    return {
        "time_us": time_us,
        "epoch": epoch,
        "formation": formation,
        "offsets_enu_m": {str(k): list(v) for k, v in {1: (0.0, 0.0, 0.0), **offsets}.items()},
        "team_of": {str(k): 0 for k in (1, *offsets)},
        "leader_of_team": {"0": 1},
        "cause": cause,
    }


def write_vehicle_log(
    path: Path,
    sysid: int,
    position: Callable[[float], np.ndarray],
    *,
    duration_s: float = DURATION_S,
    wind_enu_mps: Callable[[float], np.ndarray] | None = None,
    events: dict[float, str] | None = None,
    yaw_rad: float = math.pi / 2,
    autopilot: RealAutopilot | None = None,
) -> None:
    """Write one vehicle's tlog: heartbeat and parameter, then 50 Hz position/attitude/motors."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    mav.robust_parsing = True
    events = dict(events or {})
    with TlogWriter(path, clock_us=lambda: 0) as writer:

        def send(t_us: int, msg: mavlink.MAVLink_message) -> None:
            writer.write_frame(t_us, msg.pack(mav))

        armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        start_us = 0 if autopilot is None else autopilot.record_us(0.0)
        send(start_us, mavlink.MAVLink_heartbeat_message(2, 3, armed, CopterMode.GUIDED, 4, 3))
        send(
            start_us, mavlink.MAVLink_param_value_message(PARAM_MAX_THRUST_N.encode(), MAX_THRUST_N, 9, 1, 0)
        )
        steps = round(duration_s * RATE_HZ)
        for k in range(steps + 1):
            t_us = k * 1_000_000 // RATE_HZ
            t_s = t_us / 1e6
            boot_us = t_us
            if autopilot is not None:
                t_s = autopilot.sample_time_s(t_s)
                t_us, boot_us = autopilot.record_us(t_s), math.floor(autopilot.boot_s(t_s) * 1e6)
            ms = boot_us // 1000
            p = position(t_s)
            v = (position(t_s + 1e-3) - position(t_s - 1e-3)) / 2e-3
            local_origin = np.asarray(autopilot.local_origin_enu_m if autopilot else (0.0, 0.0, 0.0))
            pn, vn = enu_to_ned(p - local_origin), enu_to_ned(v)
            send(t_us, mavlink.MAVLink_local_position_ned_message(ms, *pn, *vn))
            roll, pitch, yaw = euler_ned_from_paper([0.0, 0.0, yaw_rad])
            send(t_us, mavlink.MAVLink_attitude_message(ms, roll, pitch, yaw, 0.0, 0.0, 0.0))
            if autopilot is not None and autopilot.geodetic_origin is not None and k % (RATE_HZ // 10) == 0:
                lat, lon, alt = geodetic_from_local_ned(enu_to_ned(p), autopilot.geodetic_origin)
                wire = (round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), round(alt * 1e3))
                speed = [round(100 * c) for c in vn]
                send(t_us, mavlink.MAVLink_global_position_int_message(ms, *wire, *speed, 0))
            pwm = round(1000 + 1000 * MOTOR_FRACTION)
            send(
                t_us,
                mavlink.MAVLink_servo_output_raw_message(boot_us % 2**32, 0, pwm, pwm, pwm, pwm, 0, 0, 0, 0),
            )
            if wind_enu_mps is not None and k % (RATE_HZ // 10) == 0:
                w = wind_enu_mps(t_s)
                direction = math.degrees(math.atan2(-w[0], -w[1])) % 360.0
                send(t_us, mavlink.MAVLink_wind_message(direction, math.hypot(w[0], w[1]), -w[2]))
            for when in [w for w in events if w <= t_s]:
                send(t_us, mavlink.MAVLink_statustext_message(2, events.pop(when).encode(), 0, 0))


def write_run(
    run_dir: Path,
    trajectory: Trajectory = diamond,
    epochs: list[dict] | None = None,
    phases: list[dict] | None = None,
    **vehicle_kwargs: object,
) -> Path:
    """A run directory with four vehicles on ``trajectory`` and the given epoch/phase timeline."""
    run_dir.mkdir(parents=True, exist_ok=True)
    for sysid in (1, 2, 3, 4):
        write_vehicle_log(
            tlog_path(run_dir, sysid), sysid, lambda t, s=sysid: trajectory(s, t), **vehicle_kwargs
        )
    records = (epochs if epochs is not None else [epoch_record(0, 0, "diamond", OFFSETS, "start")]) + (
        phases or []
    )
    lines = [json.dumps(r) for r in sorted(records, key=lambda r: r["time_us"])]
    (run_dir / "epochs.jsonl").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return run_dir

"""Preflight of one vehicle: which autopilot it is, its streams, readiness, parameters and mode.

A real autopilot is not ready when it answers: ArduPilot Copter sends LOCAL_POSITION_NED only once
its EKF has a position (about 20 s after boot for the origin, 42 s for GPS), passes its pre-arm
checks only then, takes up to a second to apply new stream rates, and undoes a GUIDED set in its
first seconds ("ArduPilot Ready" puts it back in STABILIZE). So each step here waits for what it
needs with a stated timeout, says what it is waiting for, and fails with the autopilot's own words
(its STATUSTEXTs) when it gives up. The built-in SITL in lockstep is ready at once; nothing here
waits on wall time for it, so lockstep runs stay fast and replay exactly.

Every function raises :class:`PreflightError` (a sentence naming the vehicle) on failure.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from gcs.vehicle.profiles import (
    BUILTIN_SITL,
    HOVER_TOLERANCE,
    PROFILES,
    AutopilotProfile,
    detect_profile,
    hover_mismatch,
)
from gcs.vehicle.router import CommandError, LinkTimeoutError, Router
from gcs.vehicle.view import VehicleView
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import PARAM_MASS_KG, PARAM_MAX_THRUST_N, SITL_PRODUCT_ID, SITL_VENDOR_ID
from protocols.mission import Mission
from protocols.mission_models import SITL

Say = Callable[[str], None]
_VERSION_WAIT_S = 2.0
_REQUEST_PERIOD_S = 2.0  # how often an unanswered GPS_GLOBAL_ORIGIN / HOME_POSITION request is repeated
_SAY_PERIOD_S = 5.0
_RATE_WINDOW_S = 1.0
_RATE_WAIT_S = 4.0  # ArduPilot applies a new rate up to about 1 s later
_RATE_FRACTION = 0.8  # a stream counts as running at the asked rate from this fraction of it
_MODE_WAIT_S = 15.0
_MODE_HEARTBEATS = 2  # consecutive heartbeats in the mode before it counts as set


class PreflightError(RuntimeError):
    """A vehicle is not fit to fly the mission; the message says which and why."""


@dataclass(frozen=True)
class Prepared:
    """What preflight learnt of a vehicle that the flight needs.

    Attributes:
        profile: how to fly its autopilot.
        mass_kg, max_thrust_n: the vehicle model (mission, else the vehicle's parameters).
        angle_boost: the autopilot adds its own tilt compensation to our thrust (ArduPilot).
    """

    profile: AutopilotProfile
    mass_kg: float
    max_thrust_n: float
    angle_boost: bool


def _quote(view: VehicleView, since: int, *prefixes: str) -> str:
    """The autopilot's recent words, for an error message ('' when it said nothing useful)."""
    texts = view.reasons(*prefixes, since=since)
    return f' (the autopilot said: "{"; ".join(texts[-3:])}")' if texts else ""


def declared_profile(mission: Mission, sysid: int) -> AutopilotProfile | None:
    """The profile the mission file fixes for a vehicle (its ``autopilot``, the mission's
    ``autopilot.kind``, or ``connection: sitl``), or None when it must be detected on the link."""
    vehicle = mission.vehicle(sysid)
    kind = vehicle.autopilot or mission.autopilot.kind
    if kind != "auto":
        return PROFILES[kind]
    return BUILTIN_SITL if vehicle.connection == SITL else None


def resolve_profile(router: Router, mission: Mission, sysid: int, name: str) -> AutopilotProfile:
    """The vehicle's autopilot profile: the mission's choice, else its HEARTBEAT and AUTOPILOT_VERSION."""
    declared = declared_profile(mission, sysid)
    if declared is not None:
        return declared
    autopilot = router.status.autopilot
    is_builtin = False
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        reply = router.expect("AUTOPILOT_VERSION")
        _request_message(router, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        try:
            version = router.wait(reply, _VERSION_WAIT_S, "AUTOPILOT_VERSION")
            is_builtin = (version.vendor_id, version.product_id) == (SITL_VENDOR_ID, SITL_PRODUCT_ID)
        except LinkTimeoutError:
            is_builtin = False
    profile = detect_profile(autopilot if autopilot is not None else -1, is_builtin)
    if profile is None:
        raise PreflightError(
            f"{name} reports MAV_AUTOPILOT {autopilot}, which swarm-gcs has no profile for; set "
            "autopilot.kind (ardupilot, px4 or builtin_sitl) in the mission if it behaves like one of them."
        )
    return profile


def _request_message(router: Router, message_id: int) -> None:
    """MAV_CMD_REQUEST_MESSAGE without waiting for its ACK (the message itself is the answer)."""
    router.link.send(
        mavlink.MAVLink_command_long_message(
            router.target_system,
            router.target_component,
            mavlink.MAV_CMD_REQUEST_MESSAGE,
            0,
            float(message_id),
            0,
            0,
            0,
            0,
            0,
            0,
        )
    )


def stream_rates_hz(mission: Mission, profile: AutopilotProfile) -> dict[str, float]:
    """The rates to ask for: the mission's, with position and attitude at the control rate.

    A real vehicle's metrics are computed from GLOBAL_POSITION_INT in the mission frame, so it
    streams at the control rate too; rates are capped at what the autopilot accepts.
    """
    rates_hz = dict(mission.timing.telemetry_rates_hz)
    control_hz = 1e6 / mission.timing.control_period_us
    rates_hz["LOCAL_POSITION_NED"] = rates_hz["ATTITUDE"] = control_hz
    if not profile.local_frame_is_mission_frame:
        rates_hz["GLOBAL_POSITION_INT"] = control_hz
    if profile.estimator_message is not None:
        rates_hz[profile.estimator_message] = 2.0
    return {name: min(rate, profile.max_message_rate_hz) for name, rate in sorted(rates_hz.items())}


def request_streams(
    router: Router, view: VehicleView, profile: AutopilotProfile, mission: Mission, name: str
) -> None:
    """Ask for every stream and check each answer.

    Raises:
        PreflightError: a rate was refused (with the autopilot's reason).
    """
    refused = []
    mark = view.text_mark()
    rates = stream_rates_hz(mission, profile)
    for message_name, rate_hz in rates.items():
        message_id = getattr(mavlink, f"MAVLINK_MSG_ID_{message_name}", None)
        if message_id is None:
            raise PreflightError(
                f"timing.telemetry_rates_hz names {message_name}, which is not a MAVLink message."
            )
        result = router.command_long(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(message_id), 1e6 / rate_hz), check=False
        )
        if result != mavlink.MAV_RESULT_ACCEPTED:
            refused.append(f"{message_name} at {rate_hz:g} Hz ({mavlink.enums['MAV_RESULT'][result].name})")
    if refused:
        raise PreflightError(f"{name} refused the stream rates {', '.join(refused)}{_quote(view, mark)}")


def wait_for_control_rate(
    router: Router, view: VehicleView, profile: AutopilotProfile, mission: Mission, name: str
) -> None:
    """Wait until LOCAL_POSITION_NED arrives at the rate asked for, over a one-second window.

    A real autopilot applies a new rate up to a second later, and streams positions only once its
    estimator has one: call this after :func:`wait_until_ready`.

    Raises:
        PreflightError: it does not, within a few seconds (the measured rate is named).
    """
    rate_hz = stream_rates_hz(mission, profile)["LOCAL_POSITION_NED"]
    deadline_s = router.clock_s() + _RATE_WAIT_S
    measured = 0.0
    while router.clock_s() < deadline_s:
        start_s, first = router.clock_s(), view.samples
        while router.clock_s() - start_s < _RATE_WINDOW_S:
            router.pump(0.05)
        measured = (view.samples - first) / (router.clock_s() - start_s)
        if measured >= _RATE_FRACTION * rate_hz:
            return
    raise PreflightError(
        f"{name} streams LOCAL_POSITION_NED at {measured:.0f} Hz, not the {rate_hz:g} Hz asked for "
        f"(within {_RATE_WAIT_S:g} s): the control loop needs one position per control period"
    )


def wait_until_ready(
    router: Router, view: VehicleView, profile: AutopilotProfile, timeout_s: float, *, name: str, say: Say
) -> None:
    """Wait for a position estimate, the EKF origin, the global position and the pre-arm checks.

    Raises:
        PreflightError: not ready within ``timeout_s``, naming what is missing and quoting the
            autopilot's last pre-arm reasons.
    """
    start_s = router.clock_s()
    next_request_s = next_say_s = start_s
    while True:
        missing = _readiness_missing(view, profile)
        if not missing:
            return
        now_s = router.clock_s()
        if now_s - start_s > timeout_s:
            raise PreflightError(
                f"{name} was not ready within {timeout_s:g} s: no {', no '.join(missing)}"
                f"{_quote(view, 0, 'PreArm', 'EKF', 'GPS')}"
            )
        if now_s >= next_request_s:
            next_request_s = now_s + _REQUEST_PERIOD_S
            if view.ekf_origin is None:
                _request_message(router, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
            if view.home is None:
                _request_message(router, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        if now_s >= next_say_s + _SAY_PERIOD_S:
            next_say_s = now_s
            say(f"{name}: waiting for {', '.join(missing)} ({now_s - start_s:.0f} s of {timeout_s:g} s)")
        router.pump(0.1)


def _readiness_missing(view: VehicleView, profile: AutopilotProfile) -> list[str]:
    missing = []
    if view.stamp_ms is None:
        missing.append("position estimate (LOCAL_POSITION_NED)")
    if not profile.local_frame_is_mission_frame:
        if view.ekf_origin is None:
            missing.append("EKF origin (GPS_GLOBAL_ORIGIN)")
        if view.global_position is None:
            missing.append("global position (GLOBAL_POSITION_INT)")
    if profile.estimator_message is not None and not view.absolute_position:
        missing.append(f"absolute position from the estimator ({profile.estimator_message})")
    if view.prearm_ok is False:
        missing.append("pre-arm checks passed (SYS_STATUS)")
    return missing


def check_parameters(
    router: Router, profile: AutopilotProfile, mission: Mission, sysid: int, *, name: str, say: Say
) -> Prepared:
    """Check (and, where the mission allows, set) the autopilot's parameters; read the vehicle model.

    Raises:
        PreflightError: a parameter is wrong and the mission does not allow setting it, the vehicle
            model is missing, or the autopilot's hover thrust contradicts the mission's model.
    """
    configure = mission.autopilot.configure
    try:
        for check in profile.param_checks(mission.autopilot.gcs_failsafe):
            value = router.read_param(check.name)
            if check.accepts(value):
                continue
            if not configure:
                raise PreflightError(
                    f"{name} has {check.name} = {value:g}: {check.why}. Set it to {check.wanted:g} on the "
                    "vehicle, or let swarm-gcs set it with autopilot.configure: true in the mission."
                )
            echoed = router.set_param(check.name, check.wanted)
            if not check.accepts(echoed):
                raise PreflightError(
                    f"{name} did not take {check.name} = {check.wanted:g} (it says {echoed:g})"
                )
            say(f"{name}: set {check.name} from {value:g} to {check.wanted:g}")
        model = mission.model_of(sysid)
        mass = (
            model.mass_kg
            if model.mass_kg is not None
            else _vehicle_param(router, profile, PARAM_MASS_KG, name)
        )
        thrust = (
            model.max_thrust_n
            if model.max_thrust_n is not None
            else _vehicle_param(router, profile, PARAM_MAX_THRUST_N, name)
        )
        if profile.hover_param is not None:
            hover = router.read_param(profile.hover_param)
            mismatch = hover_mismatch(hover, mass, thrust)
            if mismatch > HOVER_TOLERANCE:
                raise PreflightError(
                    f"{name} hovers at {profile.hover_param} = {hover:.3f}, but the mission's vehicle model "
                    f"({mass:g} kg, {thrust:g} N maximum thrust) gives m·g/T_max = "
                    f"{mass * 9.81 / thrust:.3f}: correct vehicle_model.mass_kg / max_thrust_n"
                )
        angle_boost = profile.kind == "ardupilot" and router.read_param("ATC_ANGLE_BOOST") != 0.0
    except LinkTimeoutError as error:
        raise PreflightError(f"{name}: {error}") from None
    return Prepared(profile, mass, thrust, angle_boost)


def _vehicle_param(router: Router, profile: AutopilotProfile, param: str, name: str) -> float:
    if profile is not BUILTIN_SITL:
        raise PreflightError(
            f"{name} ({profile.kind}) has no {param} parameter: give vehicle_model.mass_kg and "
            "max_thrust_n in the mission (or in the vehicle's model)"
        )
    return router.read_param(param)


def enter_offboard(
    router: Router, view: VehicleView, profile: AutopilotProfile, name: str, *, watch: bool
) -> None:
    """Switch to the profile's offboard mode; with ``watch``, until heartbeats show it held.

    ArduPilot acknowledges a GUIDED set in its first seconds after boot and then replaces it with
    STABILIZE, so the acknowledgement alone proves nothing: the mode counts as set when
    :data:`_MODE_HEARTBEATS` heartbeats in a row carry it, and it is set again whenever one does not.

    Raises:
        PreflightError: refused (with the autopilot's words) or not held within 15 s.
    """
    mark = view.text_mark()
    deadline_s = router.clock_s() + _MODE_WAIT_S
    target = profile.offboard_mode
    streak, seen = 0, router.status.heartbeats
    try:
        router.command_long(mavlink.MAV_CMD_DO_SET_MODE, profile.set_mode_params(target))
        while watch and streak < _MODE_HEARTBEATS:
            if router.clock_s() > deadline_s:
                raise PreflightError(
                    f"{name} did not stay in {profile.mode_name(target)} within {_MODE_WAIT_S:g} s "
                    f"(it is in {profile.mode_name(router.status.mode)}){_quote(view, mark)}"
                )
            router.pump(0.1)
            if router.status.heartbeats == seen:
                continue
            seen = router.status.heartbeats
            if router.status.mode == target:
                streak += 1
            else:
                streak = 0
                router.command_long(mavlink.MAV_CMD_DO_SET_MODE, profile.set_mode_params(target))
    except CommandError as error:
        raise PreflightError(f"{error}{_quote(view, mark)}") from None
    except LinkTimeoutError as error:
        raise PreflightError(str(error)) from None


def start_error_m(view: VehicleView, start_enu_m: tuple[float, float, float]) -> float:
    """How far (m) the vehicle stands from its mission start (NaN without a position)."""
    if view.stamp_ms is None:
        return math.nan
    return view.distance_to(start_enu_m)

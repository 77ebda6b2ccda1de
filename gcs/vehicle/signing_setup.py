"""Giving a vehicle the mission's signing key (SETUP_SIGNING), and the proof that it took.

A signed-only link needs the autopilot to hold the same key: ArduPilot and PX4 sign nothing until
SETUP_SIGNING has given them one. MAVProxy (``signing setup``), Mission Planner and QGroundControl
send it; so does ``swarm-gcs signing``, from the mission, so that the vehicle gets exactly the key
the flight will judge its frames by.

No acknowledgement comes (ArduPilot's GCS_Signing.cpp stores the key silently), so the proof is
the vehicle's own frames: once the key took, its HEARTBEAT comes signed, and a gate holding the
mission's key finds the signature good. A signed heartbeat whose signature is bad means the
vehicle holds another key.

Where it is accepted (docs/AUTOPILOTS.md, measured on ArduCopter's SITL): a vehicle without a key
takes SETUP_SIGNING on any link; one that holds a key takes it only signed with that key, or on
channel 0 (SERIAL0: USB on a flight controller, TCP 5760 + 10 K in ArduPilot's SITL), which it
trusts for setting keys up. The message goes out signed with the new key, so a vehicle that has
it already takes it anywhere; to change a key, connect over USB.
"""

from __future__ import annotations

import time

from gcs.vehicle.link import LinkClosedError, VehicleLink
from gcs.vehicle.router import LinkTimeoutError, Router
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_signing import wall_timestamp

RESEND_PERIOD_S = 1.0  # SETUP_SIGNING again while no signed heartbeat came (a datagram may be lost)


def set_up_signing(link: VehicleLink, router: Router, key: bytes, *, name: str, timeout_s: float) -> None:
    """Send ``key`` to the vehicle (again each second) until its heartbeats come signed with it.

    Nothing is waited for first: a vehicle that holds another key signs its heartbeats with that
    one, which the link's gate refuses, yet takes the new key over a link it trusts.

    Args:
        link: a link to the vehicle, signing with ``key`` and accepting unsigned frames (the
            vehicle's frames before the key took).
        router: the link's router (its target system and component get the message).
        key: the 32-byte key.
        name: how errors name the vehicle.
        timeout_s: how long to wait for a heartbeat signed with the key.

    Raises:
        UserError: none came within ``timeout_s``, saying what came instead: nothing, heartbeats
            whose signatures fail the key (it holds another), or unsigned ones (it ignored us).
    """
    deadline = time.monotonic() + timeout_s
    sent_at = -RESEND_PERIOD_S
    try:
        while (now := time.monotonic()) < deadline:
            if now - sent_at >= RESEND_PERIOD_S:
                link.send(
                    mavlink.MAVLink_setup_signing_message(
                        router.target_system, router.target_component, list(key), wall_timestamp()
                    )
                )
                sent_at = now
            try:
                beat = router.wait_heartbeat(min(RESEND_PERIOD_S, max(0.0, deadline - now)))
            except LinkTimeoutError:
                continue
            if beat.get_signed():
                return
    except LinkClosedError as error:
        raise UserError(f"{name}: {error}") from None
    counters = link.signing_counters
    refused = 0 if counters is None else counters.bad_signatures
    if refused:
        why = (
            f"its frames are signed with another key ({refused} refused): it holds one, which only a "
            "link it trusts can replace (USB, ArduPilot's SERIAL0)"
        )
    elif router.status.heartbeats == 0:
        why = "it sent no HEARTBEAT"
    else:
        why = (
            "its heartbeats still come unsigned: it ignored SETUP_SIGNING (it takes keys only over a "
            "link it trusts while it holds one: USB, ArduPilot's SERIAL0)"
        )
    raise UserError(f"{name}: the key did not take within {timeout_s:g} s on {link.connection}: {why}")

"""Assemble a ready-to-serve :class:`~sitl.simulator.Simulator` from plain options.

The CLI, the integration tests and the benchmark all build simulators the same way through
:func:`build_simulator`, so what the tests exercise is what ``swarm-gcs sitl`` runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from protocols import frames
from protocols.errors import UserError
from protocols.mavlink_profile import DEFAULT_BIND_ADDRESS, TCP_BASE_PORT
from protocols.mavlink_signing import LinkSigning
from protocols.world import World, load_world
from sitl.clock import ClockMode, WallClock, make_pacer, monotonic_s
from sitl.core.fleet import Fleet
from sitl.core.kernel import compile_now
from sitl.core.params import SimParams
from sitl.simulator import Simulator, VehiclePorts, conventional_ports


def build_fleet(count: int, world: World, physics_step_us: int = 2000, seed: int = 0) -> Fleet:
    """A fleet of ``count`` vehicles in ``world``, with noise streams seeded from ``seed``.

    Raises:
        UserError: the physics step is refused by the parameter model.
    """
    try:
        params = SimParams(physics_step_us=physics_step_us)
    except ValidationError as error:
        reasons = "; ".join(item["msg"] for item in error.errors())
        raise UserError(f"--physics-step-us {physics_step_us} refused: {reasons}.") from error
    return Fleet(count, params, world, np.random.default_rng(seed))


def build_simulator(
    count: int,
    *,
    world_path: str | Path | None = None,
    world: World | None = None,
    clock: ClockMode = ClockMode.LOCKSTEP,
    speedup: float = 1.0,
    grace_s: float = 0.5,
    bind_address: str = DEFAULT_BIND_ADDRESS,
    tcp_base_port: int = TCP_BASE_PORT,
    udp_base_port: int | None = None,
    ports: Sequence[VehiclePorts] | None = None,
    physics_step_us: int = 2000,
    control_period_us: int = 20000,
    seed: int = 0,
    wall_s: WallClock = monotonic_s,
    silence: Mapping[int, int] | None = None,
    wait_for_clients: bool = False,
    signing: Mapping[int, LinkSigning] | None = None,
) -> Simulator:
    """A simulator of ``count`` vehicles, sockets open, not yet started.

    Args:
        count: number of vehicles.
        world_path: a world file to load; ignored when ``world`` is given.
        world: the world itself (default: an empty world).
        clock: lockstep or real time.
        speedup: real-time factor (``math.inf``: as fast as possible).
        grace_s: lockstep wait for missing setpoints, wall-clock seconds.
        bind_address: where the TCP servers listen.
        tcp_base_port: vehicle i serves ``base + 10·i``; 0 picks free ports.
        udp_base_port: vehicle i sends UDP to ``base + i``; None for no UDP.
        ports: explicit per-vehicle ports, overriding the three options above.
        physics_step_us: RK4 step, µs.
        control_period_us: simulated time per step, µs.
        seed: seed of the fleet's random streams.
        wall_s: the wall clock the pacer and the sockets' housekeeping use.
        silence: system id → simulated time in µs from which that vehicle sends nothing and
            ignores what it receives (a dead radio; its physics keeps running, and it does not
            gate the lockstep clock).
        wait_for_clients: simulated time starts once every vehicle has had a client
            (:class:`sitl.simulator.Simulator`).
        signing: system id → that vehicle's MAVLink signing (sitl/endpoint.py).

    Raises:
        UserError: a bad world file, a refused option, a port that cannot be opened, or a
            silenced vehicle that does not exist.
    """
    if world is None:
        world = load_world(world_path) if world_path is not None else World()
    fleet = build_fleet(count, world, physics_step_us, seed)
    compile_now()
    if ports is None:
        ports = conventional_ports(count, bind_address, tcp_base_port, udp_base_port)
    home = frames.GeoPoint(world.home.lat_deg, world.home.lon_deg, world.home.alt_m)
    pacer = make_pacer(clock, speedup, grace_s, wall_s)
    return Simulator(
        fleet,
        ports,
        pacer,
        control_period_us,
        home,
        silence=silence,
        clock_s=wall_s,
        wait_for_clients=wait_for_clients,
        signing=signing,
    )

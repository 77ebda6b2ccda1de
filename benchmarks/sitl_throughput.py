"""Real-time factor of the SITL: physics alone, and with MAVLink telemetry at default rates.

Run by hand (not a test): ``python benchmarks/sitl_throughput.py [--counts 1 10 100 1000] [--cpu]``.

For each fleet size N it prints the real-time factor (simulated seconds per second) of

* ``bare``: :func:`sitl.core.dynamics.bare_physics_steps`, a plain vectorised numpy RK4 of the same
  model, measured in the same run (the baseline);
* ``physics``: ``Fleet.step`` with every vehicle hovering in LOITER (autopilot, mixer, wind, ground
  and collision checks included);
* ``telemetry``: the whole simulator loop (:meth:`sitl.simulator.Simulator.serve_once`) free
  running (no pacing): physics, events, one telemetry conversion for the fleet, every message due
  at the default rates packed by pymavlink and sent by UDP to a sink socket (one datagram batch
  per vehicle and control period), and the socket poll.

One MAVLink network holds at most 254 vehicles (one-byte system ids, 255 is the GCS), so the
telemetry column is measured up to N = 250 and left blank for N = 1000.

``step us``: the simulator's side of one lockstep control step over real TCP sockets, in this
process: every vehicle armed in GUIDED, a client socket per vehicle sends the step's
SET_ATTITUDE_TARGET (packed beforehand), and :meth:`~sitl.simulator.Simulator.serve_once` is timed
until it has advanced: poll, receive and decode N setpoints, ``Fleet.step``, telemetry conversion,
encoding and one TCP write per vehicle. The clients' own work is not counted. This is the
simulator's share of a lockstep mission's step time (the GCS's share comes on top).

The last line is a lockstep run end to end (``lockstep_rtf``): the ``swarm-gcs sitl`` subprocess
and a minimal GCS in this process answering every step over TCP (wall clock, two processes).

``msg/s`` is the number of MAVLink messages packed per wall-clock second. Everything runs in this
one thread, on one core. On a busy shared machine pass ``--cpu`` to time with the process's CPU
clock (what the code costs, without the time other processes take the core away). Each figure is
the best of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from protocols import frames
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_profile import MAX_VEHICLES, CopterMode
from protocols.world import World
from sitl.clock import LockstepPacer, RealTimePacer
from sitl.core import Fleet, SimParams
from sitl.core.dynamics import bare_physics_steps
from sitl.core.kernel import compile_now
from sitl.simulator import Simulator, VehiclePorts

CONTROL_PERIOD_US = 20_000
Clock = Callable[[], float]


def _armed_fleet(count: int, mode: CopterMode = CopterMode.LOITER) -> Fleet:
    """N vehicles on a 3 m grid at 10 m, armed in ``mode`` (LOITER: holding position)."""
    positions = [(3.0 * (i % 32), 3.0 * (i // 32), 10.0) for i in range(count)]
    fleet = Fleet(count, SimParams(), World(), np.random.default_rng(0), initial_pos_enu_m=positions)
    for i in range(count):
        fleet.set_mode(i, mode)
        fleet.arm(i)
    return fleet


def _periods(count: int) -> int:
    """Control periods per measurement: enough work to time, little enough to stay quick."""
    return int(min(250, max(20, 5000 // count)))


def bare_rtf(count: int, clock: Clock) -> float:
    """Real-time factor of the bare numpy RK4 with hover inputs."""
    params = SimParams()
    vehicle = params.vehicle
    state = np.zeros((12, count))
    state[10] = 10.0
    rotor = np.full((4, count), vehicle.hover_omega_rad_s)
    wind = np.zeros((3, count))
    steps = _periods(count) * CONTROL_PERIOD_US // params.physics_step_us
    dt_s = params.physics_step_us * 1e-6
    start = clock()
    bare_physics_steps(state, rotor, wind, vehicle, dt_s=dt_s, steps=steps)
    return steps * dt_s / (clock() - start)


def physics_rtf(count: int, clock: Clock) -> float:
    """Real-time factor of ``Fleet.step`` alone, hovering."""
    fleet = _armed_fleet(count)
    periods = _periods(count)
    start = clock()
    for _ in range(periods):
        fleet.step(CONTROL_PERIOD_US)
    return periods * CONTROL_PERIOD_US * 1e-6 / (clock() - start)


def telemetry_rtf(count: int, clock: Clock) -> tuple[float, float]:
    """Real-time factor and messages per second of the free-running simulator loop."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        sink_address = sink.getsockname()
        fleet = _armed_fleet(count)
        ports = [VehiclePorts(("127.0.0.1", 0), sink_address) for _ in range(count)]
        home = frames.GeoPoint(World().home.lat_deg, World().home.lon_deg, World().home.alt_m)
        with Simulator(fleet, ports, RealTimePacer(math.inf), CONTROL_PERIOD_US, home) as simulator:
            simulator.start()
            periods = _periods(count)
            sent_before = sum(endpoint.counters.sent for endpoint in simulator.endpoints)
            start = clock()
            for _ in range(periods):
                simulator.serve_once()
            elapsed = clock() - start
            sent = sum(endpoint.counters.sent for endpoint in simulator.endpoints) - sent_before
    return periods * CONTROL_PERIOD_US * 1e-6 / elapsed, sent / elapsed


def lockstep_step_us(count: int, clock: Clock, periods: int = 200) -> float:
    """Microseconds of simulator work per lockstep control step, over TCP (see the module doc)."""
    fleet = _armed_fleet(count, CopterMode.GUIDED)
    ports = [VehiclePorts(("127.0.0.1", 0)) for _ in range(count)]
    home = frames.GeoPoint(World().home.lat_deg, World().home.lon_deg, World().home.alt_m)
    sender = mavlink.MAVLink(None, 255, 190)
    thrust = SimParams().vehicle.mass_kg * 9.81 / SimParams().vehicle.max_thrust_n
    setpoints = [
        [
            sender.set_attitude_target_encode(
                20 * k, i + 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, thrust
            ).pack(sender)
            for i in range(count)
        ]
        for k in range(periods + 1)
    ]
    pacer = LockstepPacer(grace_s=60.0, speedup=math.inf)
    with Simulator(fleet, ports, pacer, CONTROL_PERIOD_US, home) as simulator:
        clients = [socket.create_connection(transport.tcp_address) for transport in simulator.transports]
        try:
            for client in clients:
                client.setblocking(False)
            simulator.start()
            elapsed = 0.0
            for k in range(periods):
                for client, frame in zip(clients, setpoints[fleet.time_us // CONTROL_PERIOD_US], strict=True):
                    client.sendall(frame)
                start = clock()
                while not simulator.serve_once():
                    pass
                elapsed += clock() - start
                for client in clients:
                    with contextlib.suppress(BlockingIOError):
                        while client.recv(1 << 16):
                            pass
                if k == 0:  # the first step puts the vehicles under offboard control: not timed
                    elapsed = 0.0
        finally:
            for client in clients:
                client.close()
    return elapsed / (periods - 1) * 1e6


def _process_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) used so far by process ``pid`` (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lockstep_rtf(count: int, periods: int = 500) -> tuple[float, float]:
    """Wall-clock real-time factor of a lockstep run of ``swarm-gcs sitl`` with a minimal GCS.

    The simulator runs as the subprocess a GCS would start; this process is the GCS: one pymavlink
    TCP link per vehicle, every vehicle armed in GUIDED, and each LOCAL_POSITION_NED answered with
    a level hover setpoint echoing its ``time_boot_ms``. The figure includes both sides' work and
    the loopback round trips, so it bounds what a mission can reach.

    Returns:
        The wall-clock real-time factor, and the CPU real-time factor: simulated time over the CPU
        time both processes used in the measured window (what an unloaded machine would reach if
        the round trips cost nothing; on a loaded machine the two processes wait for each other).
    """
    command = [sys.executable, "-m", "gcs.cli", "sitl", "--count", str(count), "--tcp-base-port", "0"]
    command += ["--clock", "lockstep", "--speedup", "inf", "--grace-s", "5"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None
        lines = [process.stdout.readline().split() for _ in range(count)]
        process.stdout.readline()  # "ready"
        links = [mavutil.mavlink_connection(line[2], source_system=255) for line in lines]
        for sysid, link in enumerate(links, start=1):
            link.wait_heartbeat(timeout=10)
            link.mav.command_long_send(sysid, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
            link.mav.command_long_send(sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        thrust = SimParams().vehicle.mass_kg * 9.81 / SimParams().vehicle.max_thrust_n
        level = [1.0, 0.0, 0.0, 0.0]
        last_ms = [-1] * count
        start_ms = start_s = None
        start_cpu_s = 0.0
        for _ in range(periods):
            for sysid, link in enumerate(links, start=1):
                position = link.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=10)
                while (later := link.recv_match(type="LOCAL_POSITION_NED", blocking=False)) is not None:
                    position = later
                last_ms[sysid - 1] = position.time_boot_ms
                link.mav.set_attitude_target_send(position.time_boot_ms, sysid, 1, 7, level, 0, 0, 0, thrust)
            if start_s is None:
                start_ms, start_s = min(last_ms), time.perf_counter()
                start_cpu_s = time.process_time() + _process_cpu_s(process.pid)
        elapsed_s = time.perf_counter() - start_s
        cpu_s = time.process_time() + _process_cpu_s(process.pid) - start_cpu_s
        simulated_s = (min(last_ms) - start_ms) / 1000.0
        return simulated_s / elapsed_s, simulated_s / cpu_s
    finally:
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=10)


def main() -> None:
    """Print one row per fleet size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[1, 10, 100, 250, 1000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cpu", action="store_true", help="time with the process CPU clock")
    parser.add_argument(
        "--lockstep", type=int, default=4, help="vehicles in the lockstep end-to-end run (0: skip)"
    )
    args = parser.parse_args()
    clock: Clock = time.process_time if args.cpu else time.perf_counter
    compile_now()  # the kernel's first call compiles it (or loads it from numba's cache): not timed
    print(
        f"{'N':>5} {'bare rtf':>10} {'physics rtf':>12} {'ratio':>6} {'telemetry rtf':>14} {'msg/s':>9}"
        f" {'step us':>9}"
    )
    for count in args.counts:
        bare = max(bare_rtf(count, clock) for _ in range(args.repeats))
        physics = max(physics_rtf(count, clock) for _ in range(args.repeats))
        ratio = bare / physics
        row = f"{count:>5} {bare:>10.1f} {physics:>12.1f} {ratio:>6.2f}"
        if count > MAX_VEHICLES:  # no system ids left: telemetry cannot be sent for this many
            print(f"{row} {'n/a':>14} {'n/a':>9} {'n/a':>9}")
            continue
        telemetry, rate = max(telemetry_rtf(count, clock) for _ in range(args.repeats))
        step_us = min(lockstep_step_us(count, clock) for _ in range(args.repeats))
        print(f"{row} {telemetry:>14.2f} {rate:>9.0f} {step_us:>9.0f}")
    if args.lockstep:
        wall, cpu = lockstep_rtf(args.lockstep)
        print(
            f"lockstep, {args.lockstep} vehicles, simulator process + minimal GCS: "
            f"{wall:.1f}x real time (wall clock), {cpu:.1f}x per CPU second of both processes"
        )


if __name__ == "__main__":
    main()

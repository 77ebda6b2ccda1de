"""Physics-only throughput of the SITL core: ``Fleet.step`` beside the bare numpy RK4 of the same model.

Run by hand (not a test): ``python benchmarks/sitl_physics.py [--counts 1 4 10 100 1000]``.

For each fleet size it prints the cost of one 2 ms physics step in three settings, best of
``--repeats`` runs (the minimum is the least disturbed by other processes on a shared machine):

* ``bare``: :func:`sitl.core.dynamics.bare_physics_steps`, RK4 only (no autopilot, wind, ground,
  collisions or bookkeeping), the baseline the issue's target is set against;
* ``offboard``: every vehicle armed in GUIDED, following a fresh attitude setpoint sent once per
  20 ms control period (what a mission in lockstep does);
* ``hold``: every vehicle hovering in LOITER on the onboard position hold.

``ratio`` is fleet / bare (target: within 2x), ``rtf`` the real-time factor of the physics alone.
On a busy shared machine pass ``--cpu`` to time with the process's CPU clock instead of the wall
clock (what the code costs, without the time other processes take the core away).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from protocols.mavlink_profile import CopterMode
from protocols.world import World
from sitl.core import Fleet, SimParams
from sitl.core.dynamics import bare_physics_steps
from sitl.core.kernel import compile_now

CONTROL_PERIOD_US = 20_000
Clock = Callable[[], float]


def _fleet(count: int, mode: CopterMode) -> Fleet:
    positions = [(3.0 * (i % 32), 3.0 * (i // 32), 10.0) for i in range(count)]
    fleet = Fleet(count, SimParams(), World(), np.random.default_rng(0), initial_pos_enu_m=positions)
    for i in range(count):
        fleet.set_mode(i, mode)
        fleet.arm(i)
    return fleet


def _time_fleet(fleet: Fleet, periods: int, send_setpoints: bool, clock: Clock) -> float:
    """Seconds per physics step spent in ``Fleet.step`` (sending the setpoints is not counted)."""
    vehicle = fleet.params.vehicle
    thrust = vehicle.mass_kg * vehicle.gravity_mps2 / vehicle.max_thrust_n
    level = np.zeros(3)
    elapsed = 0.0
    for _ in range(periods):
        if send_setpoints:
            for i in range(fleet.count):
                fleet.set_attitude_target(i, level, thrust)
        start = clock()
        fleet.step(CONTROL_PERIOD_US)
        elapsed += clock() - start
    return elapsed / (periods * CONTROL_PERIOD_US // fleet.params.physics_step_us)


def _time_bare(count: int, steps: int, clock: Clock) -> float:
    params = SimParams()
    state = np.zeros((12, count))
    state[10] = 10.0
    rotors = np.full((4, count), params.vehicle.hover_omega_rad_s)
    start = clock()
    bare_physics_steps(state, rotors, np.zeros((3, count)), params.vehicle, dt_s=2e-3, steps=steps)
    return (clock() - start) / steps


def main() -> None:
    """Measure and print one line per fleet size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[1, 4, 10, 100, 1000])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--periods", type=int, default=25, help="control periods per repeat")
    parser.add_argument("--cpu", action="store_true", help="time with the process CPU clock")
    args = parser.parse_args()
    clock = time.process_time if args.cpu else time.perf_counter
    step_s = SimParams().physics_step_us * 1e-6
    compile_now()  # the kernel's first call compiles it (or loads it from numba's cache): not timed
    header = ("N", "bare us", "offboard us", "ratio", "rtf", "hold us", "ratio", "rtf")
    print(" ".join(f"{name:>{width}}" for name, width in zip(header, (5, 9, 12, 6, 6, 9, 6, 6), strict=True)))
    for count in args.counts:
        offboard_fleet = _fleet(count, CopterMode.GUIDED)
        hold_fleet = _fleet(count, CopterMode.LOITER)
        steps = args.periods * CONTROL_PERIOD_US // SimParams().physics_step_us
        bare = min(_time_bare(count, steps, clock) for _ in range(args.repeats))
        offboard = min(_time_fleet(offboard_fleet, args.periods, True, clock) for _ in range(args.repeats))
        hold = min(_time_fleet(hold_fleet, args.periods, False, clock) for _ in range(args.repeats))
        print(
            f"{count:>5} {bare * 1e6:>9.1f} {offboard * 1e6:>12.1f} {offboard / bare:>6.2f}"
            f" {step_s / offboard:>6.1f} {hold * 1e6:>9.1f} {hold / bare:>6.2f} {step_s / hold:>6.1f}"
        )


if __name__ == "__main__":
    main()

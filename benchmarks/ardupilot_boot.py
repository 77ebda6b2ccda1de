"""Boot time and CPU of ArduPilot's Copter SITL firmware: what the ArduPilot tests cost on this machine.

Run by hand (not a test): ``python benchmarks/ardupilot_boot.py [--counts 1 4] [--speedups 1 2 4]
[--cpu-window-s 10] [--hover]``. Needs the binary of tests/support/ardupilot.py
(``$SWARM_GCS_ARDUCOPTER`` or ``../shared/autopilots/ardupilot/arducopter``).

For each speedup S and count N it boots N instances in parallel (the harness's
:class:`~tests.support.ardupilot.ArduPilotSwarm`, all kicked at once) and prints

* ``ready s``: wall seconds from boot to ready to arm in GUIDED (EKF origin, pre-arm health bit,
  EKF absolute position, position within 0.5 m of home; ``ArduPilotSwarm.wait_ready``): the
  slowest of the N, and the fastest in brackets;
* ``boot ms``: the slowest vehicle's own clock (``time_boot_ms``) at ready, which should not
  change with S or N when the firmware keeps up (its physics runs on its own clock);
* ``cpu %``: each instance's CPU (user + system, /proc/<pid>/stat) over ``--cpu-window-s`` once
  ready, in percent of one core: the mean over the N, and the sum (against the 200 % of a
  two-core machine); with ``--hover``, measured again while every vehicle hovers at 5 m in GUIDED.

The machine is shared: run it when the others are quiet, and read the figures with that in mind.

Measured here (2 shared cores, load average 3.6 at start, ArduCopter V4.7.0-dev 2598e9d4,
``--counts 1 4 --speedups 1 2 4 --hover``)::

    speedup count          ready s   boot ms cpu %/inst cpu % sum hover %/inst hover sum
          1     1      42.1 (42.1)     41966       5.2      5.2        6.4       6.4
          1     4      42.0 (41.8)     41966       4.9     19.7        5.6      22.4
          2     1      21.0 (21.0)     41966       9.3      9.3       10.0      10.0
          2     4      21.0 (20.7)     41979       6.2     25.0        7.9      31.7
          4     1      10.5 (10.5)     41966      10.3     10.3       12.1      12.1
          4     4      10.5 (10.3)     41966      10.0     39.9       11.3      45.3

Readiness is a fixed 42 s of the vehicle's own clock, so its wall time is 42 s / S; four boot in
parallel as fast as one. Four at speedup 1 take about a fifth of one core, leaving the rest of
two cores to a Python GCS.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocols.mavlink_dialect import mavlink, mavutil
from tests.support.ardupilot import (
    ArduPilotInstance,
    ArduPilotSwarm,
    InstanceSpec,
    missing_reason,
)

CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process (fields 14 and 15 of /proc/<pid>/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S


def cpu_percent(instances: list[ArduPilotInstance], window_s: float) -> list[float]:
    """Each instance's CPU over ``window_s`` of wall time, percent of one core."""
    before = [cpu_seconds(instance.pid) for instance in instances]
    started = time.monotonic()
    time.sleep(window_s)
    elapsed = time.monotonic() - started
    return [100.0 * (cpu_seconds(i.pid) - b) / elapsed for i, b in zip(instances, before, strict=True)]


def hover(instances: list[ArduPilotInstance], altitude_m: float = 5.0, timeout_s: float = 60.0) -> list:
    """GUIDED, arm and take off every vehicle (on its SERIAL0) and wait until each is near altitude."""
    links = []
    for instance in instances:
        link = mavutil.mavlink_connection(instance.connection, source_system=255, source_component=190)
        link.wait_heartbeat(timeout=10)
        link.mav.command_long_send(
            instance.sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 2e5, 0, 0, 0, 0, 0,
        )  # fmt: skip
        links.append(link)
    flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    pending = dict(zip([i.sysid for i in instances], links, strict=True))
    armed: set[int] = set()
    deadline = time.monotonic() + timeout_s
    next_try = 0.0
    while pending and time.monotonic() < deadline:
        if time.monotonic() >= next_try:  # GUIDED may be replaced by STABILIZE early on: say it again
            for sysid, link in pending.items():
                if sysid not in armed:
                    link.mav.set_mode_send(sysid, flag, 4)
                    link.mav.command_long_send(
                        sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
                    )
            next_try = time.monotonic() + 2.0
        for sysid, link in list(pending.items()):
            while (message := link.recv_match(blocking=False)) is not None:
                kind = message.get_type()
                if kind == "HEARTBEAT" and message.get_srcSystem() == sysid and sysid not in armed:
                    if message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                        armed.add(sysid)
                        link.mav.command_long_send(
                            sysid, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, altitude_m
                        )
                elif kind == "GLOBAL_POSITION_INT" and message.relative_alt > 1000 * (altitude_m - 0.3):
                    pending.pop(sysid, None)
                    break
        time.sleep(0.02)
    if pending:
        raise TimeoutError(f"vehicles {sorted(pending)} did not reach {altitude_m} m within {timeout_s} s")
    return links  # kept open by the caller while measuring


def measure(count: int, speedup: float, window_s: float, with_hover: bool) -> str:
    specs = [InstanceSpec(sysid, f"V{sysid}", (3.0 * (sysid - 1), 0.0, 0.0)) for sysid in range(1, count + 1)]
    with ArduPilotSwarm(specs, speedup=speedup) as swarm:
        readiness = swarm.wait_ready(timeout_s=300.0)
        walls = [ready.wall_s for ready in readiness.values()]
        boot_ms = max(ready.time_boot_ms for ready in readiness.values())
        idle = cpu_percent(swarm.instances, window_s)
        line = (
            f"{speedup:>7g} {count:>5d} {max(walls):>9.1f} ({min(walls):4.1f}) {boot_ms:>9d}"
            f" {sum(idle) / count:>9.1f} {sum(idle):>8.1f}"
        )
        if with_hover:
            links = hover(swarm.instances)
            flying = cpu_percent(swarm.instances, window_s)
            line += f" {sum(flying) / count:>10.1f} {sum(flying):>9.1f}"
            for link in links:
                link.close()
    return line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--speedups", type=float, nargs="+", default=[1.0])
    parser.add_argument("--cpu-window-s", type=float, default=10.0)
    parser.add_argument("--hover", action="store_true", help="also measure CPU while hovering at 5 m")
    args = parser.parse_args()
    reason = missing_reason()
    if reason is not None:
        raise SystemExit(reason)
    print(f"ArduCopter SITL boot on {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    header = f"{'speedup':>7} {'count':>5} {'ready s':>16} {'boot ms':>9} {'cpu %/inst':>9} {'cpu % sum':>8}"
    print(header + (f" {'hover %/inst':>10} {'hover sum':>9}" if args.hover else ""))
    for speedup in args.speedups:
        for count in args.counts:
            print(measure(count, speedup, args.cpu_window_s, args.hover), flush=True)


if __name__ == "__main__":
    main()

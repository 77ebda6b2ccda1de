"""What ``check``, the service and ``run`` ask of a mission before anything flies, in one place.

Beyond the file's own validation (``protocols.mission``): a closed loop that is stable on the
mission's topology (:mod:`gcs.core.stability`), a feasible obstacle plan (:mod:`gcs.core.planner`)
a take-off that keeps the minimum separation (:mod:`gcs.flight.takeoff_check`), and credentials
that load: the neighbour channel's secrets file and every vehicle's signing key. One function,
so that a mission ``check`` calls ok is the mission ``run`` flies, and one ``check`` refuses is
never flown.

How long it takes (``tests/support/mission_generator.py``'s seeds 0-40, each ``swarm-gcs check``
in a fresh process, CPU seconds with the interpreter's start and imports, about 1.7 s; the code
before and after alternated seed by seed in one run on the shared 2-core host, load 5-16):
365.7 -> 74.4 s for the 41; the slowest, seed 4 (13 vehicles), 117.9 -> 4.1 s, seed 33 (15)
75.4 -> 1.6 s, seed 0 (14 vehicles, a polygon, every split refused) 63.9 -> 2.5 s, seed 16
34.7 -> 3.7 s; now 4.1 s at most, 1.6 s the median. The time had gone into the planner's staged
transitions, which tried every group of vehicles and re-checked every pair for each
(:mod:`gcs.core.topology_switch`), and into its rollouts' pair-by-pair separations
(:mod:`gcs.core.plan_check`). A 128-vehicle grid without obstacles takes 1.8 s: the relay depth's
eigenvalues (:mod:`gcs.core.stability`), computed once per graph and shared with the agents of a
threads run. Every verdict and message is the code before's, seed for seed (and the grid's).
"""

from __future__ import annotations

from pathlib import Path

from gcs.agents.zenoh_security import mission_security
from gcs.core.plan import Plan
from gcs.core.stability import stability_problems
from gcs.flight.switching import mission_plan
from gcs.flight.takeoff_check import takeoff_problems
from gcs.vehicle.link import link_signing
from protocols.errors import UserError
from protocols.mission import Mission


def checked_plan(mission: Mission, source: str = "the mission", path: Path | None = None) -> Plan | None:
    """The mission's obstacle plan (None without obstacles), once it is known fit to fly.

    Args:
        mission: the mission.
        source: how messages name it (its file).
        path: its file, for the files it names relative to it (``zenoh.secrets``); None: a mission
            built in code, whose credentials the caller checks.

    Raises:
        UserError: one line per problem, each starting with ``source``: an unstable closed loop
            (with the computed margin), no feasible path, take-off pairs that come too close
            (each pair with its closest approach and the fix), or a secrets or key file that does
            not load (naming it).
    """
    if path is not None:
        mission_security(mission.zenoh.secrets, path, mission.swarm)
        for sysid in mission.system_ids():
            link_signing(mission, sysid)
    unstable = stability_problems(mission)
    if unstable:
        raise UserError("\n".join(f"{source}: {line}" for line in unstable))
    plan = mission_plan(mission, source)
    crossing = takeoff_problems(mission, plan)
    if crossing:
        raise UserError("\n".join(f"{source}: take-off: {line}" for line in crossing))
    return plan

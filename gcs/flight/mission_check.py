"""What ``check``, the service and ``run`` ask of a mission before anything flies, in one place.

Beyond the file's own validation (``protocols.mission``): a closed loop that is stable on the
mission's topology (:mod:`gcs.core.stability`), a feasible obstacle plan (:mod:`gcs.core.planner`)
and a take-off that keeps the minimum separation (:mod:`gcs.flight.takeoff_check`). One function,
so that a mission ``check`` calls ok is the mission ``run`` flies, and one ``check`` refuses is
never flown.
"""

from __future__ import annotations

from gcs.core.plan import Plan
from gcs.core.stability import stability_problems
from gcs.flight.switching import mission_plan
from gcs.flight.takeoff_check import takeoff_problems
from protocols.errors import UserError
from protocols.mission import Mission


def checked_plan(mission: Mission, source: str = "the mission") -> Plan | None:
    """The mission's obstacle plan (None without obstacles), once it is known fit to fly.

    Raises:
        UserError: one line per problem, each starting with ``source``: an unstable closed loop
            (with the computed margin), no feasible path, or take-off pairs that come too close
            (each pair with its closest approach and the fix).
    """
    unstable = stability_problems(mission)
    if unstable:
        raise UserError("\n".join(f"{source}: {line}" for line in unstable))
    plan = mission_plan(mission, source)
    crossing = takeoff_problems(mission, plan)
    if crossing:
        raise UserError("\n".join(f"{source}: take-off: {line}" for line in crossing))
    return plan

"""zenoh key expressions of the neighbour channel, built in this one place (no key literals elsewhere).

Layout, for a swarm id ``S`` and a MAVLink system id ``N`` (1..255):

* ``swarm/S/v/N/state``: the neighbour state that vehicle ``N`` publishes every control step;
* ``swarm/S/formation``: formation-epoch announcements (topology switches);
* ``swarm/S/alive/N``: the liveliness token that says vehicle ``N``'s agent is running;
* ``swarm/S/v/N/report``: how vehicle ``N``'s agent ended (its outcome, or its preflight error),
  published once by an agent the supervisor did not start (``--agents external``);
* ``swarm/S/land``: the supervisor's request that every agent land now (Ctrl-C, the time limit,
  an abort), for agents the supervisor cannot signal itself.

The swarm id comes from the mission file, so a bad one is a :class:`~protocols.errors.UserError`.
zenoh gives ``/`` (chunk separator), ``*`` and ``$`` (wildcards), ``#`` and ``?`` (selector
syntax) a meaning, and a chunk that starts with ``@`` is verbatim, so none of these may appear.
"""

from __future__ import annotations

from protocols.errors import UserError

ROOT = "swarm"
_FORBIDDEN_CHARACTERS = frozenset("/*$#?")
MIN_SYSID = 1
MAX_SYSID = 255


def validate_swarm_id(swarm: str) -> str:
    """Return ``swarm`` unchanged if it can be one chunk of a zenoh key expression.

    Raises:
        UserError: the id is empty, has surrounding whitespace, starts with ``@`` or holds one of
            ``/ * $ # ?``.
    """
    if not isinstance(swarm, str) or not swarm:
        raise UserError(f"The swarm id {swarm!r} is empty; give a short name such as 'alpha'.")
    if swarm != swarm.strip():
        raise UserError(f"The swarm id {swarm!r} has leading or trailing whitespace; remove it.")
    bad = sorted(_FORBIDDEN_CHARACTERS.intersection(swarm))
    if bad:
        raise UserError(
            f"The swarm id {swarm!r} contains {' '.join(bad)}, which zenoh key expressions reserve; "
            "use letters, digits, '-' or '_'."
        )
    if swarm.startswith("@"):
        raise UserError(f"The swarm id {swarm!r} starts with '@', which zenoh reserves; remove it.")
    return swarm


def validate_sysid(sysid: int) -> int:
    """Return ``sysid`` if it is a MAVLink vehicle system id (1..255; 0 is broadcast)."""
    if isinstance(sysid, bool) or not isinstance(sysid, int) or not MIN_SYSID <= sysid <= MAX_SYSID:
        raise UserError(f"The vehicle system id {sysid!r} is not an integer in {MIN_SYSID}..{MAX_SYSID}.")
    return sysid


def swarm_selector(swarm: str) -> str:
    """Key expression matching every key of ``swarm`` (what its access-control list grants members)."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/**"


def state_key(swarm: str, sysid: int) -> str:
    """Key on which vehicle ``sysid`` publishes its neighbour state."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/v/{validate_sysid(sysid)}/state"


def state_selector(swarm: str) -> str:
    """Key expression matching every vehicle's state in ``swarm``."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/v/*/state"


def formation_key(swarm: str) -> str:
    """Key on which formation epochs are announced."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/formation"


def stand_key(swarm: str) -> str:
    """Key on which agents announce where their vehicles stand before the flight (geodetic)."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/stand"


def liveliness_key(swarm: str, sysid: int) -> str:
    """Liveliness token key of vehicle ``sysid``'s agent."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/alive/{validate_sysid(sysid)}"


def liveliness_selector(swarm: str) -> str:
    """Key expression matching every agent's liveliness token in ``swarm``."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/alive/*"


def report_key(swarm: str, sysid: int) -> str:
    """Key on which vehicle ``sysid``'s agent publishes how it ended."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/v/{validate_sysid(sysid)}/report"


def report_selector(swarm: str) -> str:
    """Key expression matching every vehicle's report in ``swarm``."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/v/*/report"


def land_key(swarm: str) -> str:
    """Key on which the supervisor asks every agent of ``swarm`` to land now."""
    return f"{ROOT}/{validate_swarm_id(swarm)}/land"


def _sysid_chunk(key: str, swarm: str, prefix: tuple[str, ...], suffix: tuple[str, ...]) -> int | None:
    chunks = key.split("/")
    head = (ROOT, swarm, *prefix)
    if len(chunks) != len(head) + 1 + len(suffix):
        return None
    if tuple(chunks[: len(head)]) != head or tuple(chunks[len(head) + 1 :]) != suffix:
        return None
    text = chunks[len(head)]
    if not text.isascii() or not text.isdigit() or (len(text) > 1 and text[0] == "0"):
        return None
    sysid = int(text)
    return sysid if MIN_SYSID <= sysid <= MAX_SYSID else None


def sysid_from_state_key(swarm: str, key: str) -> int | None:
    """The system id in a state key of ``swarm``, or None when ``key`` is not one."""
    return _sysid_chunk(key, swarm, ("v",), ("state",))


def sysid_from_liveliness_key(swarm: str, key: str) -> int | None:
    """The system id in a liveliness key of ``swarm``, or None when ``key`` is not one."""
    return _sysid_chunk(key, swarm, ("alive",), ())


def sysid_from_report_key(swarm: str, key: str) -> int | None:
    """The system id in a report key of ``swarm``, or None when ``key`` is not one."""
    return _sysid_chunk(key, swarm, ("v",), ("report",))

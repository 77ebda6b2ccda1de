"""zenoh key expressions: layout, swarm-id validation, and parsing the system id back."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols import keys
from protocols.errors import UserError

SWARM_IDS = st.text(
    alphabet=st.characters(codec="utf-8", exclude_characters="/*$#?", exclude_categories=("Cs",)),
    min_size=1,
).filter(lambda s: s == s.strip() and not s.startswith("@"))
SYSIDS = st.integers(min_value=1, max_value=255)


def test_layout() -> None:
    assert keys.state_key("alpha", 3) == "swarm/alpha/v/3/state"
    assert keys.state_selector("alpha") == "swarm/alpha/v/*/state"
    assert keys.formation_key("alpha") == "swarm/alpha/formation"
    assert keys.liveliness_key("alpha", 3) == "swarm/alpha/alive/3"
    assert keys.liveliness_selector("alpha") == "swarm/alpha/alive/*"


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "a#b", "what?", "@admin", " alpha", "alpha\n"])
def test_bad_swarm_ids_are_user_errors_naming_the_id(bad: str) -> None:
    with pytest.raises(UserError, match="swarm id"):
        keys.state_key(bad, 1)
    with pytest.raises(UserError, match="swarm id"):
        keys.liveliness_selector(bad)


@pytest.mark.parametrize("bad", [0, 256, -1, True, 2.0, "3"])
def test_bad_sysids_are_user_errors(bad: object) -> None:
    with pytest.raises(UserError, match="system id"):
        keys.state_key("alpha", bad)  # type: ignore[arg-type]


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(SWARM_IDS, SYSIDS)
def test_sysid_parses_back_from_keys(swarm: str, sysid: int) -> None:
    assert keys.sysid_from_state_key(swarm, keys.state_key(swarm, sysid)) == sysid
    assert keys.sysid_from_liveliness_key(swarm, keys.liveliness_key(swarm, sysid)) == sysid
    assert keys.sysid_from_state_key(swarm, keys.liveliness_key(swarm, sysid)) is None
    assert keys.sysid_from_liveliness_key(swarm, keys.state_key(swarm, sysid)) is None


@pytest.mark.parametrize(
    "key",
    [
        "swarm/alpha/v/0/state",
        "swarm/alpha/v/256/state",
        "swarm/alpha/v/03/state",
        "swarm/alpha/v/x/state",
        "swarm/alpha/v/3/state/extra",
        "swarm/beta/v/3/state",
        "swarm/alpha/v/3",
        "other/alpha/v/3/state",
        "swarm/alpha/v/٣/state",  # a non-ASCII digit
    ],
)
def test_foreign_or_malformed_state_keys_give_none(key: str) -> None:
    assert keys.sysid_from_state_key("alpha", key) is None

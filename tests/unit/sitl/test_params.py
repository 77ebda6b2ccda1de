"""Parameters by MAVLink name: the table, reads, validated sets, read-only and refused values."""

from __future__ import annotations

import re

import numpy as np
import pytest

from protocols.mavlink_profile import PARAM_HOVER_THRUST, PARAM_MASS_KG, PARAM_MAX_THRUST_N, CopterMode
from sitl.core import ParamError, SimParams
from sitl.core.params import PARAM_TABLE, get_param, param_names
from tests.unit.sitl.conftest import fly, hover_fraction, make_fleet


def test_every_parameter_has_a_mavlink_name_and_reads_back() -> None:
    names = param_names()
    assert len(names) == len(set(names))
    assert {PARAM_MASS_KG, PARAM_MAX_THRUST_N, "FS_SP_TIMEOUT", "FS_LAND_AFTER"} <= set(names)
    params = SimParams()
    for name in names:
        assert re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name), name
        assert np.isfinite(get_param(params, name))
    assert get_param(params, PARAM_MAX_THRUST_N) == pytest.approx(4 * 0.001 * 44.0**2)
    assert get_param(params, PARAM_MASS_KG) == 0.26


def test_every_model_field_is_exposed() -> None:
    """No vehicle, autopilot, failsafe or noise field is missing from the table."""
    exposed = {(spec.section, spec.field) for spec in PARAM_TABLE.values()}
    params = SimParams()
    for section in ("vehicle", "autopilot", "failsafe", "noise"):
        for field in type(getattr(params, section)).model_fields:
            assert (section, field) in exposed, f"{section}.{field} has no parameter name"


def test_setting_the_mass_changes_the_vehicle_and_it_still_hovers() -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 5.0)])
    fleet.arm(0)
    assert fleet.set_param(PARAM_MASS_KG, 0.35) == 0.35
    assert fleet.get_param(PARAM_MASS_KG) == 0.35
    fly(fleet, 4.0)
    assert fleet.telemetry().pos_enu_m[0, 2] == pytest.approx(5.0, abs=0.05)
    assert fleet.telemetry().thrust_n[0] == pytest.approx(0.35 * 9.81, rel=0.01)


def test_hover_thrust_is_ardupilots_mot_thst_hover_and_follows_the_mass() -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 5.0)])
    assert param_names()[-1] == PARAM_HOVER_THRUST  # appended: earlier indices unchanged
    assert fleet.get_param(PARAM_HOVER_THRUST) == pytest.approx(0.26 * 9.81 / (4 * 0.001 * 44.0**2))
    fleet.set_param(PARAM_MASS_KG, 0.35)
    hover = fleet.get_param(PARAM_HOVER_THRUST)
    assert hover == pytest.approx(0.35 * 9.81 / fleet.get_param(PARAM_MAX_THRUST_N))
    assert hover == pytest.approx(hover_fraction(fleet.params))
    # It is the SET_ATTITUDE_TARGET thrust that holds the vehicle where it is.
    fleet.set_mode(0, CopterMode.GUIDED)
    fleet.arm(0)
    events = fly(fleet, 2.0, lambda _fleet: (np.zeros(3), hover))
    assert not events
    assert fleet.telemetry().pos_enu_m[0, 2] == pytest.approx(5.0, abs=0.02)


def test_tuple_fields_are_set_per_component() -> None:
    fleet = make_fleet()
    assert fleet.set_param("VEH_DRAG_Y", 0.3) == 0.3
    assert fleet.params.vehicle.drag_n_per_mps == (0.1, 0.3, 0.1)


@pytest.mark.parametrize(
    ("name", "value", "why"),
    [
        (PARAM_MAX_THRUST_N, 10.0, "read-only"),
        (PARAM_HOVER_THRUST, 0.5, "read-only"),
        ("SIM_STEP_US", 1000.0, "read-only"),
        (PARAM_MASS_KG, 1.0, "cannot fly"),
        (PARAM_MASS_KG, -0.1, "greater than or equal to 0.02"),
        (PARAM_MASS_KG, 1e-5, "greater than or equal to 0.02"),
        ("VEH_KT", 1.0, "times the weight"),
        ("VEH_JX", 1e-5, "differ by more than"),
        ("AP_OUTER_HZ", 1e-300, "greater than or equal to 1"),
        ("ATT_K1", 0.0, "greater than 0"),
        ("FS_SP_TIMEOUT", float("nan"), "finite"),
        ("NO_SUCH_PARAM", 1.0, "unknown"),
    ],
)
def test_bad_sets_are_refused_and_change_nothing(name: str, value: float, why: str) -> None:
    fleet = make_fleet()
    before = fleet.params
    with pytest.raises(ParamError, match=why):
        fleet.set_param(name, value)
    assert fleet.params == before


def test_a_new_failsafe_timeout_takes_effect() -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 5.0)])
    fleet.set_param("FS_SP_TIMEOUT", 2.0)
    fleet.set_mode(0, CopterMode.GUIDED)
    fleet.arm(0)
    fleet.set_attitude_target(0, np.zeros(3), 0.33)
    fly(fleet, 1.5)
    assert fleet.telemetry().offboard_active[0]
    fly(fleet, 0.6)
    assert not fleet.telemetry().offboard_active[0]

"""The per-vehicle control step: role → law, frames of the setpoint, limits, published acceleration."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from gcs.core.consensus import CORRECTION_HOPS
from gcs.core.gains import AccelerationLimits, ControlConfig
from gcs.core.reference import LeaderReference, ReferenceProfile, ReferenceSample
from gcs.core.vehicle_control import ControlLaw, NeighbourInput, control_step, limit_acceleration
from protocols.thrust_vector import ThrustLimits

MASS = 0.26
THRUST = ThrustLimits(mass_kg=MASS, max_thrust_n=3.0 * MASS * 9.81, max_tilt_rad=np.deg2rad(35.0))
CONFIG = ControlConfig(thrust=THRUST)
ZERO = np.zeros(3)


def _still(pos: list[float]) -> ReferenceSample:
    return ReferenceSample(np.array(pos, dtype=float), ZERO, ZERO)


def test_leader_on_its_reference_hovers_level() -> None:
    out = control_step([1.0, 2.0, 5.0], ZERO, ZERO, [], _still([1.0, 2.0, 5.0]), config=CONFIG)
    assert out.law is ControlLaw.BACKSTEPPING
    np.testing.assert_allclose(out.euler_rad, [0.0, 0.0, 0.0], atol=1e-12)
    assert out.thrust_n == pytest.approx(MASS * 9.81)
    np.testing.assert_allclose(out.acc_cmd_enu_mps2, ZERO, atol=1e-12)


def test_follower_behind_its_slot_pitches_towards_it() -> None:
    """Paper frame, yaw 0 faces east: a slot to the east needs a positive pitch θ (accelerates +x)."""
    leader = NeighbourInput([0.0, 0.0, 5.0], ZERO, ZERO, ZERO, upstream=True)
    out = control_step([-3.0, 0.0, 5.0], ZERO, [-2.0, 0.0, 0.0], [leader], None, config=CONFIG)
    assert out.law is ControlLaw.SLIDING_MODE
    np.testing.assert_allclose(out.target.pos_enu_m, [-2.0, 0.0, 5.0])
    assert out.euler_rad[1] > 0.0
    assert out.euler_rad[0] == pytest.approx(0.0, abs=1e-12)
    assert out.acc_cmd_enu_mps2[0] > 0.0


def test_follower_south_of_its_slot_rolls_left_to_go_north() -> None:
    """FLU body at yaw 0: +y (north) is the body's left, reached with a negative roll φ (Ux sψ − Uy cψ)."""
    leader = NeighbourInput([0.0, 0.0, 5.0], ZERO, ZERO, ZERO, upstream=True)
    out = control_step([0.0, -1.0, 5.0], ZERO, ZERO, [leader], None, config=CONFIG)
    assert out.euler_rad[0] < 0.0
    assert out.acc_cmd_enu_mps2[1] > 0.0


def test_yaw_setpoint_is_passed_through() -> None:
    out = control_step(ZERO, ZERO, ZERO, [], _still([0.0, 0.0, 0.0]), config=CONFIG, yaw_setpoint_rad=0.7)
    assert out.euler_rad[2] == pytest.approx(0.7)


def test_large_error_is_limited_and_the_published_acceleration_is_the_achieved_one() -> None:
    limits = AccelerationLimits(horizontal_mps2=2.0, up_mps2=1.5, down_mps2=1.0)
    config = ControlConfig(thrust=THRUST, acceleration=limits)
    out = control_step(ZERO, ZERO, ZERO, [], _still([100.0, 100.0, 100.0]), config=config)
    assert np.hypot(*out.acc_cmd_enu_mps2[:2]) == pytest.approx(2.0)
    assert out.acc_cmd_enu_mps2[2] == pytest.approx(1.5)
    np.testing.assert_allclose(out.acc_cmd_enu_mps2[0], out.acc_cmd_enu_mps2[1])
    tilt = np.arccos(np.cos(out.euler_rad[0]) * np.cos(out.euler_rad[1]))
    assert tilt <= THRUST.max_tilt_rad + 1e-12


def test_tilt_limit_shows_in_the_published_acceleration() -> None:
    """Beyond the tilt limit the vehicle cannot reach the command: neighbours must get what it flies."""
    thrust = ThrustLimits(mass_kg=MASS, max_thrust_n=3.0 * MASS * 9.81, max_tilt_rad=np.deg2rad(10.0))
    config = ControlConfig(thrust=thrust)
    out = control_step(ZERO, ZERO, ZERO, [], _still([100.0, 0.0, 0.0]), config=config)
    assert out.acc_cmd_enu_mps2[0] == pytest.approx(9.81 * np.tan(np.deg2rad(10.0)))


def test_limit_acceleration_keeps_direction_and_clips_vertical() -> None:
    limits = AccelerationLimits(horizontal_mps2=1.0, up_mps2=2.0, down_mps2=0.5)
    np.testing.assert_allclose(limit_acceleration([3.0, 4.0, -9.0], limits), [0.6, 0.8, -0.5])
    np.testing.assert_allclose(limit_acceleration([0.1, 0.2, 0.3], limits), [0.1, 0.2, 0.3])


def test_offsets_rotate_with_the_formation_heading_when_asked() -> None:
    leader = NeighbourInput([0.0, 0.0, 5.0], ZERO, ZERO, ZERO, upstream=True)
    config = ControlConfig(thrust=THRUST, rotate_offsets_with_heading=True)
    out = control_step(
        [0.0, 0.0, 5.0],
        ZERO,
        [-2.0, 0.0, 0.0],
        [leader],
        None,
        config=config,
        formation_heading_rad=np.pi / 2.0,
    )
    np.testing.assert_allclose(out.target.pos_enu_m, [0.0, -2.0, 5.0], atol=1e-12)
    fixed = control_step(
        [0.0, 0.0, 5.0],
        ZERO,
        [-2.0, 0.0, 0.0],
        [leader],
        None,
        config=CONFIG,
        formation_heading_rad=np.pi / 2.0,
    )
    np.testing.assert_allclose(fixed.target.pos_enu_m, [-2.0, 0.0, 5.0])


def test_leader_is_pulled_by_its_neighbours_by_the_configured_weight() -> None:
    # The follower at (−1, 0) with offset (−2, 0) implies the leader at (1, 0).
    follower = NeighbourInput([-1.0, 0.0, 5.0], ZERO, ZERO, [-2.0, 0.0, 0.0], upstream=False)
    for weight, expected_x in ((0.0, 0.0), (0.25, 0.2), (1.0, 0.5)):
        config = ControlConfig(thrust=THRUST, leader_neighbour_weight=weight)
        out = control_step([0.0, 0.0, 5.0], ZERO, ZERO, [follower], _still([0.0, 0.0, 5.0]), config=config)
        assert out.target.pos_enu_m[0] == pytest.approx(expected_x)


def test_follower_without_neighbours_is_refused() -> None:
    with pytest.raises(ValueError, match="neighbour"):
        control_step(ZERO, ZERO, ZERO, [], None, config=CONFIG)


@pytest.mark.parametrize("weight", [-0.1, 1.5])
def test_leader_weight_outside_unit_interval_is_refused(weight: float) -> None:
    with pytest.raises(ValueError, match="leader_neighbour_weight"):
        ControlConfig(thrust=THRUST, leader_neighbour_weight=weight)


def test_follower_feeds_forward_only_its_upstream_neighbours_accelerations() -> None:
    ahead = NeighbourInput([0.0, 0.0, 5.0], ZERO, [1.0, 0.0, 0.0], ZERO, upstream=True)
    behind = NeighbourInput([-4.0, 0.0, 5.0], ZERO, [-3.0, 0.0, 0.0], [-4.0, 0.0, 0.0], upstream=False)
    out = control_step([-2.0, 0.0, 5.0], ZERO, [-2.0, 0.0, 0.0], [ahead, behind], None, config=CONFIG)
    np.testing.assert_allclose(out.target.pos_enu_m, [-2.0, 0.0, 5.0])
    np.testing.assert_allclose(out.target.acc_enu_mps2, [1.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("hops", "passes_on"), [(1, True), (CORRECTION_HOPS - 1, True), (CORRECTION_HOPS, False)]
)
def test_a_follower_far_from_its_leader_publishes_what_it_fed_forward(hops: int, passes_on: bool) -> None:
    """Near the leader a follower publishes its command (feed-forward plus its own correction);
    from ``CORRECTION_HOPS`` on it relays the feed-forward alone, so corrections stop adding up."""
    ahead = NeighbourInput([0.0, 0.0, 5.0], ZERO, [1.0, 0.0, 0.0], ZERO, upstream=True)
    out = control_step(
        [-3.0, 0.0, 5.0], ZERO, [-2.0, 0.0, 0.0], [ahead], None, config=CONFIG, hops_to_leader=hops
    )
    assert out.acc_cmd_enu_mps2[0] > 1.5  # the correction towards the slot is on top of the 1 m/s²
    expected = out.acc_cmd_enu_mps2 if passes_on else out.target.acc_enu_mps2
    np.testing.assert_array_equal(out.feed_forward_enu_mps2, expected)


def test_the_relay_depth_of_the_config_decides_where_corrections_stop() -> None:
    """A ring scheduled to depth 2 (``gcs.core.stability``): a follower 2 hops out relays only."""
    ahead = NeighbourInput([0.0, 0.0, 5.0], ZERO, [1.0, 0.0, 0.0], ZERO, upstream=True)
    shallow = dataclasses.replace(CONFIG, correction_hops=2)
    near, far = (
        control_step(
            [-3.0, 0.0, 5.0], ZERO, [-2.0, 0.0, 0.0], [ahead], None, config=shallow, hops_to_leader=hops
        )
        for hops in (1, 2)
    )
    np.testing.assert_array_equal(near.feed_forward_enu_mps2, near.acc_cmd_enu_mps2)
    np.testing.assert_array_equal(far.feed_forward_enu_mps2, far.target.acc_enu_mps2)


def test_a_leader_publishes_its_command_however_many_hops_it_is_given() -> None:
    out = control_step(
        ZERO, ZERO, ZERO, [], _still([1.0, 0.0, 0.0]), config=CONFIG, hops_to_leader=CORRECTION_HOPS
    )
    assert out.acc_cmd_enu_mps2[0] > 0.0
    np.testing.assert_array_equal(out.feed_forward_enu_mps2, out.acc_cmd_enu_mps2)


def test_follower_without_an_upstream_neighbour_is_refused() -> None:
    behind = NeighbourInput([-4.0, 0.0, 5.0], ZERO, ZERO, [-4.0, 0.0, 0.0], upstream=False)
    with pytest.raises(ValueError, match="upstream"):
        control_step([-2.0, 0.0, 5.0], ZERO, [-2.0, 0.0, 0.0], [behind], None, config=CONFIG)


def test_control_core_imports_without_io_modules() -> None:
    """The control core is pure: it imports with zenoh, pymavlink, sockets and the SITL blocked."""
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in {'zenoh', 'pymavlink', 'socket', 'sitl'}:\n"
        "            raise ImportError(f'blocked: {name}')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import gcs.core.vehicle_control, gcs.core.reference, gcs.core.consensus\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr


def test_new_leader_reference_from_the_current_state_keeps_the_command_continuous() -> None:
    """A team leader after a topology switch: a reference started from its state asks for no jump."""
    pos, vel, acc = np.array([5.0, 5.0, 10.0]), np.array([0.4, 0.3, 0.0]), np.array([0.2, -0.1, 0.0])
    reference = LeaderReference(
        pos, [[5.0, 20.0, 10.0]], ReferenceProfile(), t0_s=30.0, start_vel_enu_mps=vel, start_acc_enu_mps2=acc
    )
    config = ControlConfig(thrust=THRUST, leader_neighbour_weight=0.0)
    out = control_step(pos, vel, ZERO, [], reference.sample(30.0), config=config)
    np.testing.assert_allclose(out.acc_cmd_enu_mps2, acc, atol=1e-9)

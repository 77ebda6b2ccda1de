"""Reading tlogs into arrays: vehicle time, frame conversions, motor and wind decoding."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.logs import TlogWriter
from gcs.telemetry import read_tlog, wind_enu_from_wind_message
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink
from tests.unit.gcs import results_synthetic as synthetic


def _writer(tmp_path: Path, name: str = "vehicle-2.tlog") -> tuple[TlogWriter, mavlink.MAVLink]:
    return TlogWriter(tmp_path / name, clock_us=lambda: 0), mavlink.MAVLink(None, srcSystem=2, srcComponent=1)


def test_synthetic_log_reads_back_positions_attitude_motors_and_parameters(tmp_path: Path) -> None:
    path = tmp_path / "vehicle-3.tlog"
    synthetic.write_vehicle_log(path, 3, lambda t: synthetic.diamond(3, t), duration_s=2.0)
    v = read_tlog(path)
    assert v.sysid == 3
    np.testing.assert_allclose(v.t_s, np.arange(101) / 50.0)
    expected = np.array([synthetic.diamond(3, t) for t in v.t_s])
    np.testing.assert_allclose(v.pos_enu_m, expected, atol=1e-5)
    np.testing.assert_allclose(v.vel_enu_mps[:, 1], synthetic.SPEED_MPS, atol=1e-4)
    np.testing.assert_allclose(v.euler_rad[:, 2], math.pi / 2, atol=1e-6)  # paper yaw: facing north
    np.testing.assert_allclose(v.motor_fraction, synthetic.MOTOR_FRACTION)
    assert v.armed.tolist() == [True]
    assert v.mode.tolist() == [4]
    assert v.params["VEH_THR_MAX_N"] == pytest.approx(synthetic.MAX_THRUST_N)


def test_ned_messages_become_enu_arrays(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    with writer:
        # North 1, east 2, down -3 (3 m up); moving north.
        writer.write_frame(
            0, mavlink.MAVLink_local_position_ned_message(40, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0).pack(mav)
        )
        # NED yaw 0 faces north: the paper's ψ = π/2; NED pitch up is paper θ negative.
        writer.write_frame(0, mavlink.MAVLink_attitude_message(40, 0.1, 0.2, 0.0, 0, 0, 0).pack(mav))
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    np.testing.assert_allclose(v.pos_enu_m, [[2.0, 1.0, 3.0]])
    np.testing.assert_allclose(v.vel_enu_mps, [[0.0, 0.5, 0.0]])
    np.testing.assert_allclose(v.euler_rad, [[0.1, -0.2, math.pi / 2]], atol=1e-6)
    assert v.t_s.tolist() == [0.04]


@pytest.mark.parametrize(
    ("direction_deg", "speed", "speed_z", "expected_enu"),
    [
        (0.0, 2.0, 0.0, (0.0, -2.0, 0.0)),  # from the north: blows south
        (90.0, 1.0, 0.0, (-1.0, 0.0, 0.0)),  # from the east: blows west
        (225.0, math.sqrt(2), 0.5, (1.0, 1.0, -0.5)),  # from the south-west, and down
    ],
)
def test_wind_message_is_a_from_direction(direction_deg, speed, speed_z, expected_enu) -> None:
    np.testing.assert_allclose(
        wind_enu_from_wind_message(direction_deg, speed, speed_z), expected_enu, atol=1e-12
    )


def test_untimed_messages_take_the_latest_vehicle_time_and_repeated_steps_are_dropped(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    with writer:
        for ms in (20, 40, 40, 60):
            writer.write_frame(0, mavlink.MAVLink_local_position_ned_message(ms, ms, 0, 0, 0, 0, 0).pack(mav))
            writer.write_frame(0, mavlink.MAVLink_wind_message(0.0, 1.0, 0.0).pack(mav))
        writer.write_frame(0, mavlink.MAVLink_statustext_message(2, b"crash: hit the ground", 0, 0).pack(mav))
        writer.write_frame(0, mavlink.MAVLink_extended_sys_state_message(0, 1).pack(mav))
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    assert v.t_s.tolist() == [0.02, 0.04, 0.06]
    assert v.pos_enu_m[:, 1].tolist() == [20.0, 40.0, 60.0]  # first of the repeated step kept
    assert v.wind_t_s.tolist() == [0.02, 0.04, 0.06]
    assert [(e.t_s, e.severity, e.text) for e in v.events] == [(0.06, 2, "crash: hit the ground")]
    assert v.landed_t_s.tolist() == [0.06]
    assert v.landed_state.tolist() == [1]


def test_servo_time_unwraps_past_32_bits(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    with writer:
        for t_us in (2**32 - 20_000, 2**32 - 1, 5):
            writer.write_frame(
                0,
                mavlink.MAVLink_servo_output_raw_message(
                    t_us % 2**32, 0, 2000, 1000, 1250, 900, 0, 0, 0, 0
                ).pack(mav),
            )
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    assert np.all(np.diff(v.motor_t_s) > 0)
    assert v.motor_t_s[-1] == pytest.approx((2**32 + 5) / 1e6)
    np.testing.assert_allclose(v.motor_fraction[0], [1.0, 0.0, 0.25, 0.0])  # PWM below 1000 clips


def test_messages_of_other_systems_are_ignored(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    stranger = mavlink.MAVLink(None, srcSystem=9, srcComponent=1)
    with writer:
        writer.write_frame(0, mavlink.MAVLink_local_position_ned_message(20, 1, 0, 0, 0, 0, 0).pack(mav))
        writer.write_frame(0, mavlink.MAVLink_local_position_ned_message(40, 9, 9, 9, 0, 0, 0).pack(stranger))
    assert read_tlog(tmp_path / "vehicle-2.tlog").t_s.tolist() == [0.02]


def test_sysid_comes_from_the_first_heartbeat_when_the_name_has_none(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path, "flight.tlog")
    with writer:
        writer.write_frame(0, mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(mav))
    assert read_tlog(tmp_path / "flight.tlog").sysid == 2


def test_missing_file_and_anonymous_log_are_user_errors(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="not found"):
        read_tlog(tmp_path / "vehicle-1.tlog")
    (tmp_path / "flight.tlog").write_bytes(b"")
    with pytest.raises(UserError, match="no HEARTBEAT"):
        read_tlog(tmp_path / "flight.tlog")

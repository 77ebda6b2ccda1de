"""Which telemetry messages a vehicle sends when: per-message intervals in simulated time.

Intervals are kept in simulated microseconds, so the rates a tool sees are simulated-time rates
in lockstep and at any speed-up. Messages go out at control-period boundaries only, so a rate
above the control rate is capped at it (one message per control period).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from protocols.mavlink_profile import DATA_STREAM_MESSAGES

_US_PER_S = 1_000_000
DISABLED = -1
"""The interval of a message that is not sent (SET_MESSAGE_INTERVAL's −1)."""
DEFAULT = 0
"""SET_MESSAGE_INTERVAL's "back to the default rate"."""
MAX_INTERVAL_US = 2**31 - 1
"""The longest interval MESSAGE_INTERVAL can report (its ``interval_us`` is an int32)."""

MAV_DATA_STREAM_ALL = 0


class StreamSchedule:
    """Per-message send intervals and next due times of one vehicle.

    A schedule made after time 0 (for a link that came later) sends each message at the same
    simulated times as one made at 0 (the whole multiples of its interval), so what a link
    receives does not depend on when, in wall time, it connected: lockstep runs replay exactly.

    Args:
        default_rates_hz: message name → default rate in Hz (``DEFAULT_MESSAGE_RATES_HZ``); a
            rate of 0 is a message that streams only once a GCS sets an interval for it.
        start_us: the simulated time the schedule starts at, µs.
    """

    def __init__(self, default_rates_hz: Mapping[str, float], start_us: int = 0) -> None:
        self._default_us = {name: _interval_us(rate) for name, rate in default_rates_hz.items()}
        self._interval_us = dict(self._default_us)
        self._next_due_us = {
            name: -(-start_us // interval) * interval if interval > 0 else 0
            for name, interval in self._interval_us.items()
        }

    def interval_us(self, name: str) -> int:
        """The current interval of ``name`` in µs, or :data:`DISABLED`."""
        return self._interval_us[name]

    def set_interval_us(self, name: str, interval_us: int) -> None:
        """SET_MESSAGE_INTERVAL semantics: −1 disables, 0 restores the default, > 0 sets µs.

        Raises:
            ValueError: ``interval_us`` is not −1..:data:`MAX_INTERVAL_US` (an interval that
                MESSAGE_INTERVAL could not report back; the command handler refuses those first).
        """
        if not DISABLED <= interval_us <= MAX_INTERVAL_US:
            raise ValueError(f"{name}: interval {interval_us} µs is outside -1..{MAX_INTERVAL_US}")
        self._interval_us[name] = self._default_us[name] if interval_us == DEFAULT else int(interval_us)

    def set_stream_rate(self, stream_id: int, rate_hz: float, start: bool) -> list[str]:
        """REQUEST_DATA_STREAM semantics: set every message of a group to ``rate_hz`` or stop it.

        Returns:
            The names of the messages changed (empty for an unknown stream id).
        """
        names = _stream_members(stream_id)
        for name in names:
            self._interval_us[name] = _interval_us(rate_hz) if start and rate_hz > 0 else DISABLED
        return names

    def due(self, t_us: int) -> list[str]:
        """The names of the messages due at ``t_us``; marks them sent."""
        due = []
        next_due_us = self._next_due_us
        for name, interval in self._interval_us.items():
            next_due = next_due_us[name]
            if interval == DISABLED or next_due > t_us:
                continue
            due.append(name)
            next_due += interval
            next_due_us[name] = next_due if next_due > t_us else t_us + interval
        return due


def _interval_us(rate_hz: float) -> int:
    return round(_US_PER_S / rate_hz) if rate_hz > 0 else DISABLED


def _stream_members(stream_id: int) -> list[str]:
    groups: Iterable[tuple[str, ...]] = (
        DATA_STREAM_MESSAGES.values()
        if stream_id == MAV_DATA_STREAM_ALL
        else [DATA_STREAM_MESSAGES.get(stream_id, ())]
    )
    return list(dict.fromkeys(name for group in groups for name in group))

"""A channel's close never raises: an undeclare that meets PyO3's borrow conflict is tried again."""

from __future__ import annotations

import zenoh

from gcs.agents import neighbours


class _Entity:
    """A zenoh entity whose undeclare fails ``failures`` times with ``error`` first."""

    def __init__(self, failures: int, error: Exception) -> None:
        self.failures, self.error, self.calls, self.undeclared = failures, error, 0, False

    def undeclare(self) -> None:
        self.calls += 1
        if self.calls <= self.failures:
            raise self.error
        self.undeclared = True


def test_a_borrowed_entity_is_undeclared_once_the_other_thread_lets_go() -> None:
    entity = _Entity(3, RuntimeError("Already borrowed"))
    neighbours._undeclare_entity(entity)
    assert entity.undeclared and entity.calls == 4


def test_an_entity_borrowed_for_good_is_left_to_its_session_without_raising() -> None:
    entity = _Entity(10**6, RuntimeError("Already borrowed"))
    neighbours._undeclare_entity(entity)
    assert not entity.undeclared and entity.calls == neighbours._UNDECLARE_TRIES


def test_an_entity_zenoh_has_already_dropped_is_not_tried_again() -> None:
    entity = _Entity(1, zenoh.ZError("undeclared"))
    neighbours._undeclare_entity(entity)
    assert entity.calls == 1

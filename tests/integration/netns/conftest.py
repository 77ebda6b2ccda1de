"""The lab fixtures: two hosts (network namespaces), with kernel links (``lab``) or links through the
delay link (``delayed_lab``); skipped saying why where they cannot be made."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.integration.netns.lab import Lab, unavailable


def _lab(delayed: bool) -> Iterator[Lab]:
    reason = unavailable()
    if reason:
        pytest.skip(reason)
    with Lab(2, "sgt", delayed=delayed) as hosts:
        yield hosts


@pytest.fixture
def lab() -> Iterator[Lab]:
    yield from _lab(delayed=False)


@pytest.fixture
def delayed_lab() -> Iterator[Lab]:
    yield from _lab(delayed=True)

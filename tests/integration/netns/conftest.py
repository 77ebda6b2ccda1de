"""The lab fixture: two hosts (network namespaces), skipped saying why where they cannot be made."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.integration.netns.lab import Lab, unavailable


@pytest.fixture
def lab() -> Iterator[Lab]:
    reason = unavailable()
    if reason:
        pytest.skip(reason)
    with Lab(2, "sgt") as hosts:
        yield hosts

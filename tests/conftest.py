"""Tests over real sockets and processes (marker ``network``) fly in real time: on a loaded
machine the scheduler can starve a 10 Hz loop long enough to trip a failsafe that the test then
(rightly) reports. Such a test is run once more when it fails; one that fails twice fails. The
deterministic tests (simulated time, pure functions) are never retried."""

import pytest


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("network") is not None:
            item.add_marker(pytest.mark.flaky(reruns=1, reruns_delay=2))

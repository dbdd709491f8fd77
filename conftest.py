"""Test-session isolation: a ROS domain of its own and localhost-only discovery.

Every test session that may start DDS participants gets a ROS_DOMAIN_ID no other test session
on the machine holds, so parallel runs never see each other; each of pytest-xdist's workers
(`make test` runs several) is a session of its own.
"""
import fcntl
import os
import tempfile
from pathlib import Path

import pytest

# Always our own, even if the shell exported one for a stack of its own (that stack and the
# tests must not see each other); LOWER_BODY_TEST_DOMAIN_ID picks it explicitly. Concurrent
# test sessions and benchmarks on one machine never share one (lower_body_bringup.domains).
if os.environ.get('LOWER_BODY_TEST_DOMAIN_ID'):
    os.environ['ROS_DOMAIN_ID'] = os.environ['LOWER_BODY_TEST_DOMAIN_ID']
else:
    from lower_body_bringup.domains import reserve_domain
    os.environ['ROS_DOMAIN_ID'] = str(reserve_domain())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MPLBACKEND', 'Agg')
# Every LOWER_BODY_* variable (the code-path switches, the description directory, the
# multicast choice) is the tests' to set: the suite tests the default paths whatever the
# caller's shell exported, and the tests of the others set them themselves.
for _name in [n for n in os.environ if n.startswith('LOWER_BODY_')]:
    if _name != 'LOWER_BODY_TEST_DOMAIN_ID':
        del os.environ[_name]


@pytest.fixture
def context():
    """An rclpy context of the test's own (its participants go away with it)."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


class _MachineLock:
    """Under pytest-xdist, this run's machine lock: shared by ordinary tests, exclusive for
    ``realtime`` ones, which then have the machine to themselves (their stacks keep
    wall-clock deadlines; the other workers wait between two of their tests). A run of
    consecutive real-time tests (a file of them) keeps it exclusive throughout, so that no
    long test of another worker slips in between two of them. A turnstile keeps a waiting
    exclusive holder from being overtaken by shared ones."""

    def __init__(self, run: str):
        folder = Path(tempfile.gettempdir())
        self._turnstile = open(folder / f'lower_body_tests_{run}.turnstile', 'a')
        self._lock = open(folder / f'lower_body_tests_{run}.lock', 'a')
        self.held = None  # None, 'shared' or 'exclusive'

    def take(self, exclusive: bool) -> None:
        kind = 'exclusive' if exclusive else 'shared'
        if self.held == kind:
            return
        self.release()
        fcntl.flock(self._turnstile, fcntl.LOCK_EX)
        fcntl.flock(self._lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        fcntl.flock(self._turnstile, fcntl.LOCK_UN)
        self.held = kind

    def release(self) -> None:
        if self.held is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self.held = None


_RUN = os.environ.get('PYTEST_XDIST_TESTRUNUID')  # None: one process, nothing beside a test
_MACHINE = _MachineLock(_RUN) if _RUN is not None else None


def _realtime(item) -> bool:
    return item is not None and item.get_closest_marker('realtime') is not None


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Setup, call and teardown of every test under the machine lock (a module's fixtures
    are set up in its first test's setup and torn down in its last one's teardown); an
    exclusive hold lasts while the next test is real-time too."""
    if _MACHINE is None:
        yield
        return
    _MACHINE.take(_realtime(item))
    try:
        yield
    finally:
        if not (_realtime(item) and _realtime(nextitem)):
            _MACHINE.release()

"""Test-session isolation: a ROS domain of its own and localhost-only discovery.

Every test session that may start DDS participants gets a ROS_DOMAIN_ID no other test session
on the machine holds, so parallel runs never see each other; each of pytest-xdist's workers
(`make test` runs several) is a session of its own.
"""
import contextlib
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


@contextlib.contextmanager
def _machine(exclusive: bool):
    """Under pytest-xdist, hold this run's machine lock for one test: shared by ordinary
    tests, exclusive for a ``realtime`` one, which then has the machine to itself (its
    stack keeps wall-clock deadlines; the other workers wait between two of their tests).
    A turnstile keeps a waiting exclusive test from being overtaken by shared ones."""
    run = os.environ.get('PYTEST_XDIST_TESTRUNUID')
    if run is None:  # one process: nothing runs beside the test
        yield
        return
    folder = Path(tempfile.gettempdir())
    with open(folder / f'lower_body_tests_{run}.turnstile', 'a') as turnstile, \
            open(folder / f'lower_body_tests_{run}.lock', 'a') as lock:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        fcntl.flock(lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        fcntl.flock(turnstile, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Setup, call and teardown of every test under :func:`_machine` (a module's fixtures
    are set up in its first test's setup and torn down in its last one's teardown)."""
    with _machine(item.get_closest_marker('realtime') is not None):
        yield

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


#: Test files that run beside real-time tests, without the machine lock: one process each,
#: no stack, no participant on another worker's domain; to a real-time stack they are one
#: busy core, which the real-time tests are made to bear (a CPU hog beside the suite). The
#: packages whose code may not import rclpy (the maths, the robot, the contract), and the
#: pure checks and fuzzers. Listed heaviest first: they are scheduled beside the real-time
#: files (pytest_collection_modifyitems).
BESIDE_REALTIME = ('test/test_fuzz.py', 'test/test_wire_fuzz.py', 'test/test_input_bounds.py',
                   'src/lower_body_control/test/', 'src/lower_body_description/test/',
                   'src/lower_body_msgs_py/test/', 'test/test_architecture.py',
                   'test/test_description_fidelity.py', 'test/test_docs.py', 'test/test_lint.py')
_ROOT = Path(__file__).resolve().parent


def _beside_realtime(path) -> int | None:
    """The rank of ``path`` in :data:`BESIDE_REALTIME`, or None if it takes the lock."""
    rel = Path(path).resolve().relative_to(_ROOT).as_posix()
    return next((i for i, p in enumerate(BESIDE_REALTIME) if rel.startswith(p)), None)


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``--dist=loadgroup --no-loadscope-reorder``, as ``make test``
    runs it): each file is one work unit (an ``xdist_group`` of its own), but the files with
    real-time tests make one unit together, dealt first, and the files that run beside them
    come next, heaviest first: while one worker runs the real-time tests, holding the
    machine, the other runs those files instead of waiting for it. The rest keeps its
    order."""
    if _MACHINE is None:
        return
    files: dict = {}
    for item in items:
        files.setdefault(item.path, []).append(item)
    realtime = [f for f, its in files.items() if any(_realtime(i) for i in its)]
    beside = sorted((f for f in files if f not in realtime and _beside_realtime(f) is not None),
                    key=lambda f: (_beside_realtime(f), str(f)))
    rest = [f for f in files if f not in realtime and f not in beside]
    for f in files:
        group = 'realtime' if f in realtime else Path(f).resolve().relative_to(_ROOT).as_posix()
        for item in files[f]:
            item.add_marker(pytest.mark.xdist_group(group))
    items[:] = [i for f in realtime + beside + rest for i in files[f]]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Setup, call and teardown of every test under the machine lock (a module's fixtures
    are set up in its first test's setup and torn down in its last one's teardown); an
    exclusive hold lasts while the next test is real-time too. The files of
    :data:`BESIDE_REALTIME` take no lock."""
    if _MACHINE is None or _beside_realtime(item.path) is not None:
        yield
        return
    _MACHINE.take(_realtime(item))
    try:
        yield
    finally:
        if not (_realtime(item) and _realtime(nextitem)):
            _MACHINE.release()

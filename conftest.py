"""Test-session isolation: a ROS domain of its own and localhost-only discovery.

Every test session that may start DDS participants gets a ROS_DOMAIN_ID no other test session
on the machine holds, so parallel runs never see each other; each of pytest-xdist's workers
(`make test` runs several) is a session of its own.
"""
import os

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

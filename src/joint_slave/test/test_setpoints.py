"""Which set-points a slave keeps and which one a tick uses (joint_slave.setpoints)."""
from joint_slave.setpoints import SetpointBuffer
from lower_body_msgs_py.values import Setpoint

MS = 1_000_000


def sp(stamp_ms: int, position: float = 0.0) -> Setpoint:
    return Setpoint(stamp_ms * MS, position, valid_for_ns=5 * MS)


def test_a_tick_uses_the_newest_setpoint_stamped_at_or_before_it():
    buf = SetpointBuffer()
    assert buf.offer(sp(0, 1.0), last_tick_ns=-1)
    assert buf.offer(sp(5, 2.0), last_tick_ns=-1)  # sent a period ahead
    assert buf.at(4 * MS).position_rad == 1.0
    assert buf.at(5 * MS).position_rad == 2.0
    assert buf.at(-1) is None


def test_a_setpoint_resent_after_a_newer_one_is_filed_in_order():
    """Lockstep with a lost datagram: the master re-sends sp(5) after sp(10) got through."""
    buf = SetpointBuffer()
    buf.offer(sp(0), -1)
    buf.offer(sp(10, 3.0), 4 * MS)
    assert buf.at(5 * MS).stamp_ns == 0  # sp(0) expires at 5 ms: the tick at 5 ms must wait
    assert buf.offer(sp(5, 2.0), 4 * MS)
    assert [s.stamp_ns // MS for s in buf.items] == [0, 5, 10]
    assert buf.at(7 * MS).position_rad == 2.0


def test_a_repeated_stamp_is_a_resend_and_an_expired_one_is_stale():
    buf = SetpointBuffer()
    assert buf.offer(sp(10), 9 * MS)
    assert not buf.offer(sp(10, 9.0), 9 * MS)           # re-send: the first copy stays
    assert buf.at(10 * MS).position_rad == 0.0
    assert not buf.offer(sp(0), 5 * MS)                 # [0, 5) ms is over at the 5 ms tick
    assert buf.offer(sp(1), 5 * MS)                     # [1, 6) ms is not
    assert [s.stamp_ns // MS for s in buf.items] == [1, 10]


def test_a_late_setpoint_that_is_the_newest_is_kept():
    """Real time on a loaded machine: past its interval, but still the best there is."""
    buf = SetpointBuffer()
    buf.offer(sp(0), -1)
    assert buf.offer(sp(5, 1.0), 12 * MS)
    assert buf.at(12 * MS).position_rad == 1.0


def test_only_the_newest_are_kept():
    buf = SetpointBuffer(keep=3)
    for k in range(6):
        buf.offer(sp(5 * k), -1)
    assert [s.stamp_ns // MS for s in buf.items] == [15, 20, 25]

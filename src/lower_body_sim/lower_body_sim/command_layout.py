"""The layout of one joint's effort commands that the C effort gate reads in place.

A slave's effort commands keep one layout (``lower_body_msgs_py.cdr.JointEntryReader``):
the same length and the same skeleton bytes, only the stamp and the effort change. The
sim's Python path reads every command it gets through the joint's reader and then tells
the joint's :class:`CommandLayout` what the reader now knows (:func:`follow`): that layout
if it is a command for this joint with one effort (what ``effort_command_from_entry``
accepts), else none. The gate takes a message only if :meth:`CommandLayout.effort_at`
finds it of that layout; every other message goes to the Python path, which learns.
"""
from __future__ import annotations

from lower_body_sim.loop_state import twin


class CommandLayout:
    """The reference of ``_simloop.CommandLayout``."""

    __slots__ = ('_length', '_segments', '_effort_at')

    def __init__(self):
        self.forget()

    length = property(lambda self: self._length, doc="the layout's length, -1 if none")
    segments = property(lambda self: self._segments, doc='its skeleton')

    def learn(self, length: int, segments: tuple, effort_at: int) -> bool:
        """The layout to read in place: ``length`` bytes whose ``segments`` ((start, end,
        bytes), ...) are fixed, the effort at ``effort_at``; False (and none known) if it
        leaves no place for a stamp and an effort."""
        if type(segments) is not tuple:
            raise TypeError('CommandLayout.learn: segments is a tuple')
        if length < 12 or effort_at < 12 or effort_at + 8 > length:
            self.forget()
            return False
        for seg in segments:
            if (type(seg) is not tuple or len(seg) != 3 or not isinstance(seg[0], int)
                    or not isinstance(seg[2], bytes)):
                raise TypeError('CommandLayout.learn: segments of (start, end, bytes)')
            if seg[0] < 0 or seg[0] + len(seg[2]) > length:
                self.forget()
                return False
        self._length, self._segments, self._effort_at = length, segments, effort_at
        return True

    def forget(self) -> None:
        """No layout known."""
        self._length, self._segments, self._effort_at = -1, (), -1

    def effort_at(self, raw) -> int:
        """The effort's offset if ``raw`` has the layout, else -1."""
        if type(raw) is not bytes or self._length < 0 or len(raw) != self._length:
            return -1
        for start, _end, fixed in self._segments:
            if raw[start:start + len(fixed)] != fixed:
                return -1
        return self._effort_at


def make_command_layout():
    """A :class:`CommandLayout` of the process's twin (``loop_state``)."""
    return twin(CommandLayout, 'CommandLayout')()


def follow(layout, reader, joint: str) -> None:
    """Tell ``layout`` what ``reader`` (the joint's ``JointEntryReader``) knows after a read."""
    known = reader._known  # (stamp, f64, names, counts, index, (at_p, at_v, at_e))
    if (len(known) == 6 and known[2] == [joint] and known[3][2] == 1
            and known[5][2] is not None):
        layout.learn(reader._length, reader._segments, known[5][2])
    else:
        layout.forget()

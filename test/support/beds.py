"""The two-host test bed (network namespaces and a veth link) as a pytest fixture body."""
from __future__ import annotations

from typing import Callable

import pytest
from lower_body_bringup.netns import TwoHosts


def two_host_bed(salt: int, unavailable: Callable[[], str | None], what: str):
    """Yield an open :class:`TwoHosts` of ``salt``, closed and checked gone afterwards;
    skip, naming ``what``, where ``unavailable()`` gives a reason."""
    reason = unavailable()
    if reason:
        pytest.skip(f'{what} unavailable: {reason}')
    bed = TwoHosts(salt=salt).open()
    try:
        yield bed
    finally:
        bed.close()
        assert not bed.exists(), 'network namespaces left behind'

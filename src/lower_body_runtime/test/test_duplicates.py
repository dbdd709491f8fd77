"""One node per name (lower_body_runtime.duplicates): the rule, on claims and a fake graph."""
from __future__ import annotations

import subprocess
import sys

from lower_body_runtime.duplicates import TOGETHER_S, Claim, Claims, HostNameLock, Verdict, judge

S = 1_000_000_000
TOGETHER_NS = round(TOGETHER_S * S)


def claim(node: str, start_s: float, id_: str) -> Claim:
    return Claim(node, round(start_s * S), id_, 100, 'host')


class Graph:
    """A fake ROS graph: how many nodes of each name, how many claim writers each."""

    def __init__(self, nodes: dict[str, int] | None = None,
                 claimers: dict[str, int] | None = None):
        self.nodes, self.writers = nodes or {}, claimers or {}

    def nodes_named(self, node):
        return self.nodes.get(node, 0)

    def claimers(self, node):
        return self.writers.get(node, 0)


def test_the_clearly_younger_refuses_the_older_keeps_and_together_is_both_alike():
    old, new = claim('/master', 10.0, 'a'), claim('/master', 10.0 + 2 * TOGETHER_S, 'b')
    assert judge(new, old, TOGETHER_NS) is Verdict.REFUSE
    assert judge(old, new, TOGETHER_NS) is Verdict.KEEP
    close = claim('/master', 10.0 + TOGETHER_S, 'c')  # at the edge: together
    assert judge(old, close, TOGETHER_NS) is judge(close, old, TOGETHER_NS) is Verdict.TOGETHER
    same = claim('/master', 10.0, 'd')  # the very same stamp: no tie to break, both alike
    assert judge(old, same, TOGETHER_NS) is judge(same, old, TOGETHER_NS) is Verdict.TOGETHER


def test_a_node_judges_only_claims_of_its_own_name_each_once_never_its_own():
    own = claim('/master', 10.0, 'own')
    book = Claims(own, TOGETHER_NS)
    assert book.hear(own) is None
    assert book.hear(claim('/right_knee_pitch_slave', 5.0, 's')) is None
    older = claim('/master', 5.0, 'o')
    assert book.hear(older) is Verdict.REFUSE
    assert book.hear(older) is None  # heard before (a second delivery)
    assert not book.conflicts


def test_two_starts_together_are_a_conflict_on_both_sides_until_the_graph_has_one_left():
    a, b = claim('/master', 10.0, 'a'), claim('/master', 10.0 + TOGETHER_S / 2, 'b')
    books = {'a': Claims(a, TOGETHER_NS), 'b': Claims(b, TOGETHER_NS)}
    assert books['a'].hear(b) is Verdict.TOGETHER and books['b'].hear(a) is Verdict.TOGETHER
    for book in books.values():
        assert set(book.conflicts) == {'/master'}
        assert book.settle(Graph(claimers={'/master': 2})) == []  # both still up
    assert books['a'].settle(Graph(claimers={'/master': 1})) == ['/master']  # b left
    assert not books['a'].conflicts


def test_a_bystander_sees_a_conflict_of_any_name():
    master = Claims(claim('/master', 1.0, 'm'), TOGETHER_NS)
    for c in (claim('/lower_body_sim', 3.0, 'x'),
              claim('/lower_body_sim', 3.0 + TOGETHER_S / 2, 'y')):
        assert master.hear(c) is None
    assert set(master.conflicts) == {'/lower_body_sim'}
    # a slave restarted long after its predecessor (e.g. a respawn) is no conflict
    for c in (claim('/right_knee_pitch_slave', 3.0, 'p'),
              claim('/right_knee_pitch_slave', 9.0, 'q')):
        master.hear(c)
    assert set(master.conflicts) == {'/lower_body_sim'}


def test_a_node_of_its_name_that_announced_nothing_is_counted_not_judged():
    book = Claims(claim('/master', 10.0, 'own'), TOGETHER_NS)
    assert book.unannounced(Graph(nodes={'/master': 1})) == 0  # only itself
    assert book.unannounced(Graph(nodes={'/master': 2})) == 1
    book.hear(claim('/master', 20.0, 'late'))  # a younger one, which announced itself
    assert book.unannounced(Graph(nodes={'/master': 2})) == 0


def test_a_claim_survives_its_wire_format_and_anything_else_is_no_claim():
    c = Claim.new('/master', 123 * S)
    assert Claim.decode(c.encode()) == c and c.pid > 0 and len(c.id) == 32
    assert Claim.decode('not json') is None and Claim.decode('{"node": "/x"}') is None
    assert Claim.decode('[1, 2]') is None


def test_the_host_lock_of_a_name_is_held_until_released_and_names_its_holder(tmp_path):
    first, second = claim('/master', 1.0, 'a'), claim('/master', 5.0, 'b')
    held = HostNameLock(7, '/master', str(tmp_path))
    assert held.take(first) is None
    assert HostNameLock(7, '/master', str(tmp_path)).take(second) == first
    assert HostNameLock(8, '/master', str(tmp_path)).take(second) is None  # another domain
    assert HostNameLock(7, '/ns/master', str(tmp_path)).take(second) is None  # another name
    held.release()
    assert HostNameLock(7, '/master', str(tmp_path)).take(second) is None


def test_a_killed_holder_leaves_its_name_free(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import sys, time\n'
         'from lower_body_runtime.duplicates import Claim, HostNameLock\n'
         f'lock = HostNameLock(7, "/sim", {str(tmp_path)!r})\n'
         'assert lock.take(Claim("/sim", 1, "a", 1, "h")) is None\n'
         'print("held", flush=True)\n'
         'time.sleep(600)\n'], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'held'
        assert HostNameLock(7, '/sim', str(tmp_path)).take(claim('/sim', 2.0, 'b')) is not None
        holder.kill()
        holder.wait(timeout=60)
        assert HostNameLock(7, '/sim', str(tmp_path)).take(claim('/sim', 3.0, 'c')) is None
    finally:
        holder.kill()
        holder.wait(timeout=60)


def test_an_unwritable_lock_directory_leaves_the_name_to_the_claims(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('')  # a file where the directory would be
    lock = HostNameLock(7, '/master', str(blocker))
    assert lock.take(claim('/master', 1.0, 'a')) is None
    assert lock.path is None

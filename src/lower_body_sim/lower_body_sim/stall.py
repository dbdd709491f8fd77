"""What the sim says when a lockstep step stays unanswered by slaves that are not lost."""
from __future__ import annotations


def stall_message(step: int, stalled_s: float, missing: list[str], absent: list[str],
                  resent: int) -> tuple[str, bool]:
    """(message, deaf): why step ``step`` waits for the slaves of ``missing``, of which
    those in ``absent`` are not on the graph; ``deaf``: some are up and do not answer (an
    error, not a start-up still under way)."""
    deaf = [j for j in missing if j not in absent]
    why = []
    if absent:
        why.append(f'no slave of {absent} is on the graph (nothing publishes its effort '
                   'commands): start it')
    if deaf:
        why.append(f'the slaves of {deaf} are up but do not answer: a slave that '
                   'receives no /joint_states never answers. On one host /joint_states '
                   'is multicast on the loopback interface: LOWER_BODY_MULTICAST=0 keeps '
                   'it unicast (README)')
    return (f'sim: lockstep step {step} unanswered for {stalled_s:.1f} s by the slaves of '
            f'{missing} (re-sent {resent} times in all): ' + '; '.join(why) + '.', bool(deaf))

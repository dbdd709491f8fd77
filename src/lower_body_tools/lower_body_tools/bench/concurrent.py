"""Two checkouts' stacks side by side: which needs less CPU per step.

``python -m lower_body_tools.bench.concurrent OTHER_CHECKOUT [--rounds 3] [--window 10]
[--clock lockstep|realtime]``

A host's speed can drift between minutes by more than most single changes make, so
alternating runs of old and new code decide little. Here both stacks run at the same
time, on two ROS domains, for the same window: both see the same host, each gets about
half the two cores, and the one that needs less CPU per step makes more steps. Each round
prints steps/s and CPU per step (all of a stack's processes) of both; a change is worth
keeping when it wins every round. In real time both step at 1 kHz: the CPU per step and
the share of steps whose commands came late decide. OTHER_CHECKOUT is a
source tree of this repository (e.g. ``git worktree add /tmp/base HEAD~1``); this
checkout is the one whose package runs this module.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from lower_body_bringup.domains import reserve_domain

_ONE_RUN = """
import json, sys
try:
    from lower_body_tools.bench.distributed import run_stack
except ImportError:  # a checkout from before the tools had a package of their own
    from lower_body_master.bench.distributed import run_stack
r = run_stack(legs=sys.argv[1], mode=sys.argv[2], window_s=float(sys.argv[3]),
              clock_mode=sys.argv[4])
print(json.dumps({'steps_per_s': r.steps_per_s, 'cpu': sum(r.cpu_percent.values()),
                  'missed': r.deadline_miss_rate, 'errors': r.errors}))
"""


def _env(tree: Path | None, domain: int) -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    if tree is not None:  # that checkout's packages before the installed (editable) ones
        env['PYTHONPATH'] = os.pathsep.join(str(p) for p in sorted((tree / 'src').iterdir())
                                            if p.is_dir())
    else:
        env.pop('PYTHONPATH', None)
    return env


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('other', type=Path, help='the other checkout (its src/ is used)')
    p.add_argument('--rounds', type=int, default=3)
    p.add_argument('--window', type=float, default=10.0, help='measured seconds per round')
    p.add_argument('--mode', default='ppd', choices=('ppd', 'ctc'))
    p.add_argument('--legs', default='right', choices=('right', 'both'))
    p.add_argument('--clock', default='lockstep', choices=('lockstep', 'realtime'))
    args = p.parse_args(argv)
    if not (args.other / 'src' / 'lower_body_master').is_dir():
        p.error(f'{args.other} is not a checkout of this repository (no src/lower_body_master)')
    if not list((args.other / 'src').glob('*/*/*.so')):
        print(f'concurrent: {args.other} has no compiled extension built in place: it runs its '
              'Python paths (build them: python setup.py build_ext --inplace in each package)',
              file=sys.stderr)
    domains = (reserve_domain(), reserve_domain())  # none a test session here holds
    for k in range(args.rounds):
        procs = {name: subprocess.Popen(
            [sys.executable, '-c', _ONE_RUN, args.legs, args.mode, str(args.window),
             args.clock],
            env=_env(tree, domains[i]), stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True)
            for i, (name, tree) in enumerate((('other', args.other), ('this', None)))}
        for name, proc in procs.items():
            out, _ = proc.communicate()
            try:
                r = json.loads(out.strip().splitlines()[-1])
            except (IndexError, ValueError):
                print(f'round {k + 1} {name}: failed (exit {proc.returncode})')
                continue
            if not r['steps_per_s']:
                print(f'round {k + 1} {name}: no step in the window: {r["errors"][:1]}')
                continue
            missed = (f'  {100 * r["missed"]:.2f} % of steps late'
                      if args.clock == 'realtime' else '')
            print(f'round {k + 1} {name:5s} {r["steps_per_s"]:7.1f} steps/s  '
                  f'{r["cpu"] / r["steps_per_s"] * 10:.3f} ms CPU per step{missed}'
                  + (f'  errors: {r["errors"][:1]}' if r['errors'] else ''), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

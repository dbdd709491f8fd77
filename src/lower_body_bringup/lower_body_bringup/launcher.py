"""A small launcher: sim, master, slaves (and the recorder) as separate processes.

ROS 2 ``launch`` is not installable from PyPI, so this is the minimum a launch file gives:
one process per node started with ``--ros-args`` (name remap and ``-p`` parameters), every
output line prefixed with its node's name, a clean shutdown of all of them on Ctrl-C /
SIGTERM or when the master ends its task (SIGINT, then SIGTERM, then SIGKILL), children
that die with the launcher (PR_SET_PDEATHSIG), and a non-zero exit if any node failed.

A node that dies is reported at once, and the others keep running, so that the safety
chain acts (a lost slave: the sim brakes its joint, the master stops the motion and ends
the run once braked); the launcher stops the rest when the master has exited or
:data:`CRASH_WAIT_S` after the death, or, with ``--keep-running``, on Ctrl-C.
``--respawn`` restarts a dead slave with its command line (real time only).

    lower_body_launch --legs right --mode ctc --clock-mode lockstep --record run.mcap
"""
from __future__ import annotations

import argparse
import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from lower_body_bringup.stack import NodeSpec, StackSpec

_PR_SET_PDEATHSIG = 1

#: After a node died, the longest the launcher keeps the others up for the master's safe stop
#: [s, wall]. The master ends a run stopped by a lost slave once it is braked and settled:
#: detection (real time 50 ms; lockstep 2 s of grace) + brake_after_s + settle_s of sim time,
#: about 3 s of wall time in lockstep. A stack whose master does not end by then is stopped.
CRASH_WAIT_S = 10.0
#: After the master died by a signal, the time left to the slaves' own watchdog (hold, then
#: brake 0.3 s after the last set-point) before everything is stopped [s, wall].
MASTER_LOST_WAIT_S = 1.0
#: How often ``--respawn`` restarts one slave before it gives up on it.
MAX_RESPAWNS = 3


def _die_with_parent() -> None:  # runs in the child before exec
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def write_params_file(spec: NodeSpec, folder: Path) -> Path:
    """The node's parameters as a ROS parameter YAML (``node: ros__parameters: ...``)."""
    path = folder / f'{spec.name}.yaml'
    path.write_text(yaml.safe_dump({spec.name: {'ros__parameters': spec.parameters}}))
    return path


#: Every node's SROS2 enclave lies under this path (docs/security.md).
ENCLAVE_ROOT = '/lower_body'
#: A role's enclave name where it differs from the role.
_ENCLAVE_NAMES = {'foxglove': 'live_view'}


def enclave(spec: NodeSpec) -> str:
    """The node's SROS2 enclave, one per node: ``/lower_body/slaves/<joint>`` for a slave,
    else ``/lower_body/<role>`` (the live view's: ``/lower_body/live_view``)."""
    if spec.role == 'slave':
        return f'{ENCLAVE_ROOT}/slaves/{spec.parameters["joint"]}'
    return f'{ENCLAVE_ROOT}/{_ENCLAVE_NAMES.get(spec.role, spec.role)}'


def command(spec: NodeSpec, params_files: list[Path | str],
            enclaves: bool = False) -> list[str]:
    """The command line that starts one node (``python -m module --ros-args ...``); later
    parameter files override earlier ones. ``enclaves``: with ``--enclave`` (its
    :func:`enclave`), which rcl uses when ``ROS_SECURITY_ENABLE`` is true."""
    cmd = [sys.executable, '-m', spec.module, '--ros-args', '-r', f'__node:={spec.name}']
    for path in params_files:
        cmd += ['--params-file', str(path)]
    if enclaves:
        cmd += ['--enclave', enclave(spec)]
    return cmd


def describe_exit(returncode: int) -> str:
    """'exit code 2' or 'killed by SIGKILL (exit code -9)'."""
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f'signal {-returncode}'
        return f'killed by {name} (exit code {returncode})'
    return f'exit code {returncode}'


class LogLines(list):
    """A file-like sink for :class:`Launcher`'s ``log`` that keeps its lines (in quiet
    mode: the nodes' errors)."""

    def write(self, text: str) -> None:
        if text.strip():
            self.append(text.rstrip())

    def flush(self) -> None:
        pass


@dataclass
class Child:
    """A started node process (``command``: its command line, for a respawn)."""

    spec: NodeSpec
    process: subprocess.Popen
    reader: threading.Thread
    command: list[str] | None = None
    respawns: int = 0


class Launcher:
    """Starts the nodes of a :class:`StackSpec` and supervises them."""

    def __init__(self, spec: StackSpec, params_file: str | None = None, quiet: bool = False,
                 log=None, respawn: bool = False, crash_wait_s: float = CRASH_WAIT_S,
                 enclaves: bool = False):
        """``respawn``: restart a dead slave (at most :data:`MAX_RESPAWNS` times);
        ``crash_wait_s``: see :data:`CRASH_WAIT_S` (not applied when the spec keeps the
        stack running, ``exit_when_done`` False); ``enclaves``: give each node its SROS2
        enclave (:func:`command`)."""
        self.spec = spec
        self.params_file = params_file
        self.quiet = quiet
        self.log = sys.stdout if log is None else log  # an empty LogLines is falsy
        self.respawn = respawn
        self.crash_wait_s = crash_wait_s
        self.enclaves = enclaves
        self.children: list[Child] = []
        self._lock = threading.Lock()
        self._stopping = False

    def _pump(self, name: str, stream) -> None:
        width = max(len(c.name) for c in self.spec.nodes())
        for raw in iter(stream.readline, b''):
            line = raw.decode(errors='replace').rstrip()
            if self.quiet and ' ERROR' not in line and 'Traceback' not in line \
                    and 'Error' not in line:
                continue
            with self._lock:
                print(f'[{name:<{width}}] {line}', file=self.log, flush=True)
        stream.close()

    def _say(self, text: str) -> None:
        with self._lock:
            print(text, file=self.log, flush=True)

    def _spawn(self, ns: NodeSpec, cmd: list[str]) -> Child:
        env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                env=env, preexec_fn=_die_with_parent)
        reader = threading.Thread(target=self._pump, args=(ns.name, proc.stdout),
                                  daemon=True)
        reader.start()
        return Child(ns, proc, reader, cmd)

    def start(self) -> None:
        """Start every node."""
        self._tmp = tempfile.TemporaryDirectory(prefix='lower_body_launch_')
        for ns in self.spec.nodes():
            files = [write_params_file(ns, Path(self._tmp.name))]
            if self.params_file:  # the user's file has the last word
                files.append(self.params_file)
            self.children.append(self._spawn(ns, command(ns, files, self.enclaves)))

    def _respawn(self, index: int) -> bool:
        """Restart the dead slave ``children[index]`` with its command line; False once it
        has been restarted :data:`MAX_RESPAWNS` times."""
        old = self.children[index]
        if self.spec.clock_mode == 'lockstep':
            # Measured: the barrier then stalls for good. The new slave answers no step before
            # its first set-point, and the master, waiting for that step's state, sends none.
            self._say(f'launcher: {old.spec.name} not restarted: in lockstep a restarted slave '
                      'would stall the barrier (--respawn works in real time)')
            return False
        if old.respawns >= MAX_RESPAWNS or not old.command:
            self._say(f'launcher: {old.spec.name} not restarted: it died '
                      f'{old.respawns + 1} times')
            return False
        old.reader.join(timeout=1.0)
        new = self._spawn(old.spec, old.command)
        new.respawns = old.respawns + 1
        self.children[index] = new
        self._say(f'launcher: restarted {old.spec.name} (pid {new.process.pid}); it rejoins '
                  'braked: call /lower_body/master/enable to resume')
        return True

    def wait(self, timeout_s: float | None = None) -> int:
        """Run until the master exits, or ``timeout_s``; then stop all.

        A node that dies is reported at once (one line: its name and exit code or signal);
        the others keep running so that the sim and the master make the safe stop, until the
        master exits or ``crash_wait_s`` has passed (without ``exit_when_done``: until
        Ctrl-C). With ``respawn`` a dead slave is restarted. Returns 0 when the master
        finished its task and nothing failed, else non-zero.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        keep_running = not self.spec.exit_when_done
        failed: list[str] = []
        codes: dict[int, int] = {}  # pid -> exit code of each process that failed
        died: dict[str, int] = {}   # node -> the exit code it failed with (last time)
        stop_at = None  # when to stop after a death, wall (monotonic)
        reason = ''
        while True:
            now = time.monotonic()
            master = next(c for c in self.children if c.spec.role == 'master')
            for i, c in enumerate(list(self.children)):
                rc = c.process.poll()
                if rc in (None, 0) or c.process.pid in codes:
                    continue
                codes[c.process.pid] = rc
                died[c.spec.name] = rc
                failed.append(c.spec.name)
                if c is master:
                    if rc < 0:  # killed: leave the slaves their own hold, then brake
                        self._say(f'launcher: {c.spec.name} died, {describe_exit(rc)}; the '
                                  f'slaves hold, then brake; stopping every node in '
                                  f'{MASTER_LOST_WAIT_S:.0f} s')
                    continue
                respawned = (self.respawn and c.spec.role == 'slave' and not self._stopping
                             and self._respawn(i))
                then = ('restarting it' if respawned else
                        'the other nodes keep running for the safe stop' +
                        ('' if keep_running else
                         f' (stopping them when the master exits, at most in '
                         f'{self.crash_wait_s:.0f} s)'))
                self._say(f'launcher: {c.spec.name} died, {describe_exit(rc)}; {then}')
                if not keep_running and stop_at is None:
                    stop_at = now + self.crash_wait_s
                    reason = (f'launcher: the master did not end the run within '
                              f'{self.crash_wait_s:.0f} s of the failure: stopping every node')
            if master.process.poll() is not None:
                if master.process.returncode < 0 and not self._stopping:
                    end = time.monotonic() + MASTER_LOST_WAIT_S
                    while time.monotonic() < end and not self._stopping:
                        time.sleep(0.05)
                break
            if self._stopping:
                break
            if stop_at is not None and now > stop_at:
                self._say(reason)
                break
            if deadline is not None and now > deadline:
                failed.append('timeout')
                break
            time.sleep(0.05)
        self.stop()
        for name in dict.fromkeys(failed):
            self._say(f'launcher: {name} failed (exit code {died.get(name, "-")})')
        master = next(c for c in self.children if c.spec.role == 'master')
        return 1 if failed or master.process.returncode != 0 else 0

    def stop(self, grace_s: float = 5.0) -> None:
        """SIGINT every node still running, then SIGTERM, then SIGKILL."""
        self._stopping = True
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0),
                            (signal.SIGKILL, 2.0)):
            alive = [c for c in self.children if c.process.poll() is None]
            if not alive:
                break
            for c in alive:
                c.process.send_signal(sig)
            end = time.monotonic() + wait_s
            while time.monotonic() < end and any(c.process.poll() is None for c in alive):
                time.sleep(0.02)
        for c in self.children:
            c.process.wait()
            c.reader.join(timeout=2.0)
        if getattr(self, '_tmp', None) is not None:
            self._tmp.cleanup()
            self._tmp = None


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options of ``lower_body_launch``."""
    p = argparse.ArgumentParser(prog='lower_body_launch', description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('--legs', choices=('right', 'left', 'both'), default='right',
                   help='the legs whose joints get a slave each (5 or 10 slaves; 6 or 12 '
                        'with --robot ankle_roll)')
    p.add_argument('--mode', choices=('ppd', 'ctc'), default='ppd',
                   help='ppd: each joint alone (the paper); ctc: with the computed-torque '
                        'feed-forward of the master')
    p.add_argument('--clock-mode', choices=('lockstep', 'realtime'), default='lockstep')
    p.add_argument('--task', choices=('paper', 'walk', 'turn', 'ground_walk', 'hold', 'none'),
                   default='paper',
                   help='ground_walk: walk on the ground (needs --legs both and --base '
                        'planarized or floating)')
    p.add_argument('--base', choices=('fixed', 'planarized', 'floating'), default='fixed',
                   help="the sim's base: fixed (in the air), planarized (on the ground, "
                        'the pelvis on a planarizer: x, z, pitch), floating (free)')
    p.add_argument('--robot', choices=('paper', 'ankle_roll'), default='paper',
                   help='the robot description: paper (five joints a leg) or ankle_roll '
                        '(an ankle roll after each ankle pitch: six a leg, 12 slaves)')
    p.add_argument('--paper-start', action='store_true',
                   help='joints start at 0 while the trajectory starts elsewhere (the paper)')
    p.add_argument('--duration', type=float, default=5.0,
                   help='task duration [s]: the paper trajectory, or the walk')
    p.add_argument('--link-compensation', choices=('none', 'sag'), default='none',
                   help="the master's set-point correction for elastic joints: sag raises "
                        'each motor reference by g(q_d)/k so that the link reaches q_d '
                        '(with the sim\'s links: flexible; ppd only; docs/flexible-links.md)')
    p.add_argument('--record', metavar='FILE.mcap', help='record every topic to this file')
    p.add_argument('--params-file', help='ROS parameter YAML passed to every node')
    p.add_argument('--keep-running', action='store_true',
                   help='do not stop when the task is done, nor after a node died '
                        '(Ctrl-C to stop)')
    p.add_argument('--respawn', action='store_true',
                   help='real time: restart a slave process that died, with the same '
                        'command line (it rejoins braked: call /lower_body/master/enable)')
    p.add_argument('--timeout', type=float, default=None, help='wall-time limit [s]')
    p.add_argument('--tf', action='store_true',
                   help='also run state_publisher: /robot_description and /tf (Pinocchio FK)')
    p.add_argument('--foxglove', action='store_true',
                   help='also serve the run live to Foxglove (WebSocket, see --foxglove-port)')
    p.add_argument('--foxglove-port', type=int, default=8765)
    p.add_argument('--enclaves', action='store_true',
                   help='start each node with its SROS2 enclave (--ros-args --enclave '
                        '/lower_body/...); used where ROS_SECURITY_ENABLE=true, see '
                        'docs/security.md')
    p.add_argument('--rt-priority', type=_priority, default=0, metavar='0-99',
                   help='real-time mode: run the 1 kHz loop (sim and slaves) under SCHED_FIFO '
                        'at this priority (needs CAP_SYS_NICE or RLIMIT_RTPRIO; 0: off)')
    args = p.parse_args(argv)
    if args.task == 'ground_walk' and (args.base == 'fixed' or args.legs != 'both'):
        p.error('--task ground_walk walks on the ground: it needs --legs both and --base '
                'planarized or floating')
    problem = check_rt_priority(args)
    if problem:
        p.error(problem)
    return args


def _priority(text: str) -> int:
    from lower_body_runtime.scheduling import check_priority
    try:
        return check_priority(int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer in [0, 99], got {text!r}') \
            from None


#: Up to this many CPUs, SCHED_FIFO for the loop is refused next to a recorder.
SMALL_MACHINE_CPUS = 2


def check_rt_priority(args: argparse.Namespace, cpus: int | None = None) -> str:
    """Why ``--rt-priority`` cannot go with the rest of the command line ('' if it can).

    With a recorder next to the 1 kHz loop, 2 cores are not enough: the slaves then
    publish their servo state too, the recorder takes every message, and the FIFO loop
    leaves the master (default scheduler) too little CPU to send its set-points, so the
    slaves brake (on the default scheduler the same run is fine, with more deadline misses).
    With the master and the recorder under FIFO too (below the loop), the kernel's RT
    throttling stops every FIFO thread for the last 50 ms of each second, longer than the
    liveliness lease: worse. ``--tf`` and ``--foxglove`` were not tried with it.
    """
    cpus = os.cpu_count() if cpus is None else cpus
    if args.rt_priority and args.record and args.clock_mode == 'realtime' \
            and (cpus or 1) <= SMALL_MACHINE_CPUS:  # lockstep ignores the priority
        return (f'--rt-priority with --record on {cpus} CPUs: the 1 kHz loop under SCHED_FIFO '
                'and the recorder need more than this machine has (measured: the master '
                'starved and the slaves braked); drop one of them')
    return ''


def spec_from_args(a: argparse.Namespace) -> StackSpec:
    """The run described by the command line."""
    return StackSpec(legs=a.legs, mode=a.mode, clock_mode=a.clock_mode, task=a.task,
                     paper_start=a.paper_start, record=a.record, duration_s=a.duration,
                     exit_when_done=not a.keep_running, tf=a.tf, foxglove=a.foxglove,
                     foxglove_port=a.foxglove_port, realtime_priority=a.rt_priority,
                     base=a.base, link_compensation=a.link_compensation, robot=a.robot)


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``lower_body_launch``."""
    args = parse_args(argv)
    launcher = Launcher(spec_from_args(args), args.params_file, respawn=args.respawn,
                        enclaves=args.enclaves)

    def _on_signal(signum, _frame):
        launcher._stopping = True

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    from lower_body_runtime.dds_profile import stack_dds_summary, use_stack_dds_profile

    use_stack_dds_profile()  # the nodes inherit the choice; say it once, here
    print(f'launcher: {stack_dds_summary()}', flush=True)
    launcher.start()
    return launcher.wait(args.timeout)


if __name__ == '__main__':
    sys.exit(main())

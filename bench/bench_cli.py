"""The answer time of each graph verb of `mo2mo`, through the graph daemon and without it
(--no-daemon: the call discovers the graph itself), beside each other on one real graph, plus
the time `status` takes to say there is no graph.

    source scripts/setup.sh && python bench/bench_cli.py [--calls 3] [--domain 77]

Brings up `mo2mo up` (all nodes, one process each) on a private localhost domain, waits for it
to be ready, then, with no daemon running, times a first graph verb (it starts the daemon and
answers itself: cli/daemon.autostart), how long until the daemon it started answers, and the
calls after it (through that daemon), for `status` and `node list` each; then calls each verb
--calls times each way, alternating (a daemon call, a direct call, ...) so that both see the
same load. Each time is the wall time of
the whole `mo2mo` process as a user's shell sees it (Python start-up included). Prints p50 and
max per verb and way and their ratio (direct p50 / daemon p50),
the load average before and after, then stops the daemon and the graph.
The e-stop goes last (it latches), with `mode bilateral` after each to resume.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile
import time

MO2MO = Path(sys.executable).parent / 'mo2mo'

VERBS = [
    ['status'],
    ['mode'],
    ['params', 'get', '/bilateral_controller', 'kp'],
    ['params', 'list', '/bilateral_controller'],
    ['topics'],
    ['node', 'list'],
    ['node', 'info', '/bilateral_controller'],
    ['mode', 'bilateral'],
]
ESTOP = [['estop'], ['mode', 'bilateral']]


def timed(args: list[str], env: dict, timeout: float = 120) -> tuple[float, int, str]:
    start = time.monotonic()
    done = subprocess.run([str(MO2MO), *args], capture_output=True, text=True, env=env,
                          timeout=timeout)
    return time.monotonic() - start, done.returncode, done.stderr.strip()


def first_call(verb: list[str], env: dict, calls: int, times: dict, failures: list) -> None:
    """No daemon running: `mo2mo VERB` once (it starts one and answers itself), the time until
    that daemon answers a ping (from the call's start), then VERB calls more times (through
    it); each printed, the times kept as (VERB, 'first call') and (VERB, 'after it')."""
    from mo2mo_ros.cli import daemon
    subprocess.run([str(MO2MO), 'daemon', 'stop'], env=env, capture_output=True)
    name = ' '.join(verb)
    start = time.monotonic()
    seconds, code, said = timed(verb, env)
    if code != 0:
        failures.append(f'{name} (first call): exit {code}: {said[-200:]}')
    times[(name, 'first call')] = [seconds]
    answer = None
    while answer is None and time.monotonic() - start < 120:
        answer = daemon.ping(1.0, env)
        if answer is None:
            time.sleep(0.05)
    serving = time.monotonic() - start
    if answer is None:
        failures.append(f'{name}: no daemon answered 120 s after the first call started one')
        return
    after = []
    for _ in range(calls):
        seconds, code, said = timed(verb, env)
        after.append(seconds)
        if code != 0:
            failures.append(f'{name} (after the first): exit {code}: {said[-200:]}')
    times[(name, 'after it')] = after
    print(f'{name}: the first call (no daemon: starts one, answers itself) '
          f'{times[(name, "first call")][0]:.2f} s; its daemon (pid {answer["pid"]}) answered '
          f'a ping {serving:.2f} s after that call began (asked from its end on); the next '
          f'{calls}: '
          + ' '.join(f'{t:.2f}' for t in after) + ' s')


def load() -> str:
    return ' '.join(f'{x:.2f}' for x in os.getloadavg())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--calls', type=int, default=3, help='calls per verb and way')
    parser.add_argument('--domain', type=int, default=77, help='the private ROS_DOMAIN_ID')
    options = parser.parse_args()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(options.domain),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.pop('MO2MO_NO_DAEMON', None)
    print(f'load average before: {load()} ({os.cpu_count()} cores)')

    empty = {**env, 'ROS_DOMAIN_ID': str((options.domain + 1) % 102)}
    subprocess.run([str(MO2MO), 'daemon', 'stop'], env=empty, capture_output=True)
    # no graph (another domain): how long until "no graph on ROS_DOMAIN_ID" reaches stderr, the
    # daemon off and on (it sees no status either)
    for way, extra in (('direct', ['--no-daemon']), ('daemon', [])):
        if way == 'daemon':
            subprocess.run([str(MO2MO), 'daemon', 'start'], env=empty, capture_output=True)
        start = time.monotonic()
        process = subprocess.Popen([str(MO2MO), 'status', '--timeout', '30', *extra], env=empty,
                                   stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
        first = process.stderr.readline()
        said_s = time.monotonic() - start
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=60)
        print(f'no graph, {way}: "{first.strip()[:60]}..." after {said_s:.2f} s')
    subprocess.run([str(MO2MO), 'daemon', 'stop'], env=empty, capture_output=True)

    out = Path(tempfile.mkdtemp(prefix='bench_cli_'))
    with open(out / 'up.log', 'w') as log:
        up = subprocess.Popen([str(MO2MO), 'up', '--output-dir', str(out)], stdout=log,
                              stderr=subprocess.STDOUT, start_new_session=True, env=env)
    times: dict[tuple[str, str], list[float]] = {}
    failures = []
    try:
        seconds, code, said = timed(['status', '--wait', '--timeout', '240', '--no-daemon'], env,
                                    timeout=300)
        if code != 0:
            raise SystemExit(f'the graph did not become ready: {said}\n'
                             + (out / 'up.log').read_text()[-2000:])
        print(f'graph ready ({seconds:.1f} s after `mo2mo up`); load {load()}')
        for verb in (['status'], ['node', 'list']):
            first_call(verb, env, options.calls, times, failures)
        started, code, said = timed(['daemon', 'start'], env)
        print(f'daemon start (one runs: the last verb started it): {started:.2f} s (exit {code})')
        time.sleep(3.0)                              # its discovery, once
        for verb in VERBS + ESTOP:
            for _ in range(options.calls if verb not in ESTOP else 1):
                for way, extra in (('daemon', []), ('direct', ['--no-daemon'])):
                    seconds, code, said = timed([*verb, *extra], env)
                    times.setdefault((' '.join(verb), way), []).append(seconds)
                    if code != 0:
                        last = said.splitlines()[-1] if said else ''
                        failures.append(f'{" ".join(verb)} ({way}): exit {code}: {last[:200]}')
                    if verb == ['estop']:            # resume before the direct e-stop
                        timed(['mode', 'bilateral'], env)
        asked = subprocess.run([str(MO2MO), 'daemon', 'status'], env=env, capture_output=True,
                               text=True)
        print(f'{asked.stdout.strip()}: the daemon calls went through it')
        # the e-stop where no daemon runs (stopped): the socket refused, the call direct
        subprocess.run([str(MO2MO), 'daemon', 'stop'], env=env, capture_output=True)
        seconds, code, said = timed(['estop'], env)
        times[('estop', 'no daemon up')] = [seconds]
        timed(['mode', 'bilateral', '--no-daemon'], env)
    finally:
        subprocess.run([str(MO2MO), 'daemon', 'stop'], env=env, capture_output=True)
        up.send_signal(signal.SIGINT)
        try:
            up.wait(timeout=120)
        except subprocess.TimeoutExpired:
            os.killpg(up.pid, signal.SIGKILL)
    print(f'\nload average after: {load()}')
    print(f'{"verb":<38} {"daemon p50":>10} {"max":>6} {"direct p50":>10} {"max":>6} '
          f'{"direct/daemon":>13}  calls')
    verbs = list(dict.fromkeys(verb for verb, _ in times))
    for verb in verbs:
        through, direct = times.get((verb, 'daemon')), times.get((verb, 'direct'))
        if through and direct:
            ratio = statistics.median(direct) / statistics.median(through)
            print(f'{verb:<38} {statistics.median(through):10.2f} {max(through):6.2f} '
                  f'{statistics.median(direct):10.2f} {max(direct):6.2f} {ratio:12.1f}x  '
                  f'{len(through)}+{len(direct)}')
    for (verb, way), values in times.items():
        if way not in ('daemon', 'direct'):
            print(f'{verb} ({way}): {statistics.median(values):.2f} s'
                  + (f' p50, max {max(values):.2f} s, {len(values)} calls'
                     if len(values) > 1 else ''))
    for failure in failures:
        print(f'FAILED {failure}')
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())

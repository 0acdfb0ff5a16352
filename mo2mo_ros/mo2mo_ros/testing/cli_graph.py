"""`mo2mo` from tests: the executable beside this Python, a run of it with its output, and a
graph `mo2mo up` started, ready, and stopped as Ctrl-C stops it.

    with up_graph(tmp_path / 'graph') as (up, status):   # status: `mo2mo status --wait`'s text
        result = mo2mo('write', '永', '--skill', 'expert')
"""
from __future__ import annotations

from contextlib import contextmanager
import os
from pathlib import Path
import signal
import subprocess
import sys

#: the `mo2mo` executable of this environment (the console script beside sys.executable)
MO2MO = Path(sys.executable).parent / 'mo2mo'
#: [s] the longest one `mo2mo` run may take before the test calls it hung
HANG_S = 300
#: [s] start-up of a whole graph: process starts and discovery (more on a busy machine)
READY_S = 240.0
#: [s] how long `mo2mo up` may take to stop its nodes after Ctrl-C
STOP_S = 120


def mo2mo(*args, timeout: float = HANG_S, env=None) -> subprocess.CompletedProcess:
    """`mo2mo ARGS...`, its stdout and stderr captured as text."""
    return subprocess.run([str(MO2MO), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


@contextmanager
def up_graph(out_dir: Path, *up_args, ready_s: float = READY_S, env=None):
    """`mo2mo up --output-dir out_dir UP_ARGS...` in a session of its own (its output in
    out_dir/up.log), yielded as (the process, `mo2mo status --wait`'s text) once the graph is
    ready; after, SIGINT (Ctrl-C) and the wait for it, SIGKILL of its process group past
    STOP_S. AssertionError with up's log when the graph does not become ready."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / 'up.log'
    with open(log_path, 'w') as log:
        up = subprocess.Popen([str(MO2MO), 'up', '--output-dir', str(out_dir), *map(str, up_args)],
                              stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                              env=env)
    try:
        status = mo2mo('status', '--wait', '--timeout', ready_s, timeout=ready_s + 60, env=env)
        assert status.returncode == 0, status.stderr + log_path.read_text()
        yield up, status.stdout
    finally:
        up.send_signal(signal.SIGINT)
        try:
            up.wait(timeout=STOP_S)
        except subprocess.TimeoutExpired:
            os.killpg(up.pid, signal.SIGKILL)
            up.wait()

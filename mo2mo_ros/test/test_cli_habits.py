"""The habits a ROS user brings (issue 30): `source scripts/setup.sh` leaves the shell as it was,
`mo2mo topics` hides the hidden topics, `echo --field`, `hz` on the stamps' clock, `node list` /
`node info`, as ros2cli's verbs behave; on a real graph started by `mo2mo up`.

setup.sh is sourced by an interactive bash in a copy of the repository's setup inputs (the
requirements, the interface sources, the package's manifests and the venv's stamps; the venv's
bin/ linked), so nothing it could do reaches this venv; where a setup would redo a step there
(`setup.sh --check`) the test says so and does not run."""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess

import pytest

ROOT = Path(__file__).resolve().parents[2]          # the repository
SETUP = ROOT / 'scripts' / 'setup.sh'


def setup_copy(tmp_path: Path) -> Path:
    """A root holding setup.sh and its inputs; .venv/ has the stamps and the real bin/."""
    root = tmp_path / 'root'
    (root / 'scripts').mkdir(parents=True)
    shutil.copy(SETUP, root / 'scripts' / 'setup.sh')
    shutil.copy(ROOT / 'requirements.txt', root)
    for folder in ('mo2mo_msgs', 'vendor'):
        shutil.copytree(ROOT / folder, root / folder)
    (root / 'mo2mo_ros').mkdir()
    for name in ('setup.py', 'setup.cfg', 'package.xml'):
        shutil.copy(ROOT / 'mo2mo_ros' / name, root / 'mo2mo_ros')
    (root / '.venv').mkdir()
    for stamp in (ROOT / '.venv').glob('.stamp-*'):
        shutil.copy(stamp, root / '.venv')
    (root / '.venv' / 'bin').symlink_to(ROOT / '.venv' / 'bin')
    check = subprocess.run(['bash', str(root / 'scripts' / 'setup.sh'), '--check'],
                           capture_output=True, text=True, timeout=120)
    if check.returncode != 0:
        pytest.skip(f'the venv is not up to date ({check.stdout.strip()}): run scripts/setup.sh')
    return root


#: what an interactive shell holds that a sourced file could change, written to the file $1 by
#: the shell itself (a command substitution's subshell would not show set -e)
SHELL_STATE = '{ echo "flags $-"; set +o; shopt -p; trap -p; declare -F; umask; } > '


def interactive(script: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """bash -i -c script (a user's terminal: job control messages aside)."""
    return subprocess.run(['bash', '-i', '-c', script], cwd=cwd, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL,
                          env={**os.environ, **(env or {})})


def test_sourced_setup_leaves_the_shell_options_as_they_were(tmp_path):
    root = setup_copy(tmp_path)
    env = {'PATH': os.environ['PATH'].replace(f'{ROOT}/.venv/bin:', '')}
    result = interactive(
        f'unset AMENT_PREFIX_PATH ROS_LOG_DIR MO2MO_ROOT; {SHELL_STATE} before; '
        'source scripts/setup.sh; echo "sourced: $?"; '
        f'{SHELL_STATE} after; cmp -s before after && echo same-state || diff before after; '
        'source scripts/setup.sh; echo "PATH=$PATH"; echo "AMENT=$AMENT_PREFIX_PATH"; '
        'echo "ROOT=$MO2MO_ROOT"; echo "LOG=$ROS_LOG_DIR"; '
        'false; echo still-here', root, env)
    out = result.stdout
    assert 'sourced: 0' in out, out + result.stderr
    assert 'same-state' in out, out               # set -e / pipefail would show in the diff
    assert out.rstrip().endswith('still-here'), out   # a failing command leaves the shell open
    assert result.returncode == 0, result.stderr
    lines = dict(line.split('=', 1) for line in out.splitlines() if '=' in line)
    assert lines['PATH'].split(':').count(f'{root}/.venv/bin') == 1, lines['PATH']   # twice: once
    assert lines['AMENT'] == f'{root}/.venv', lines['AMENT']
    assert lines['ROOT'] == str(root) and lines['LOG'] == f'{root}/log/ros', lines
    assert (root / 'log' / 'ros').is_dir()
    assert 'environment ready' in result.stderr, result.stderr


def test_a_failed_setup_fails_fast_executed_and_leaves_a_sourcing_shell_unchanged(tmp_path):
    root = tmp_path / 'bare'                       # no venv: setup would create one ...
    (root / 'scripts').mkdir(parents=True)
    shutil.copy(SETUP, root / 'scripts' / 'setup.sh')
    broken = {'MO2MO_PYTHON': str(tmp_path / 'no-such-python')}   # ... with a missing python
    executed = subprocess.run(['bash', str(root / 'scripts' / 'setup.sh')], capture_output=True,
                              text=True, timeout=120, env={**os.environ, **broken})
    assert executed.returncode != 0, executed.stderr
    assert 'environment ready' not in executed.stderr, executed.stderr
    assert 'no-such-python' in executed.stderr, executed.stderr

    result = interactive(
        f'{SHELL_STATE} before; path=$PATH; source scripts/setup.sh; echo "sourced: $?"; '
        f'{SHELL_STATE} after; cmp -s before after && [ "$path" = "$PATH" ] && '
        'echo same-state; false; echo still-here', root, broken)
    assert 'sourced: 1' in result.stdout, result.stdout + result.stderr
    assert 'same-state' in result.stdout and 'still-here' in result.stdout, result.stdout
    assert 'your shell is unchanged' in result.stderr, result.stderr
    assert not (root / '.venv').exists()

    usage = subprocess.run(['bash', str(root / 'scripts' / 'setup.sh'), '--bogus'],
                           capture_output=True, text=True, timeout=60)
    assert usage.returncode == 2 and '--check' in usage.stderr, usage.stderr

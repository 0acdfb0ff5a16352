"""The code base is ruff-clean under ruff.toml (pyflakes, syntax, pycodestyle errors and warnings).

Runs the ruff pinned in requirements.txt from this interpreter's environment on the repository
root (both packages and bench/), without a cache, so the result never depends on an earlier run.
Fix a finding, or change ruff.toml when a rule is wrong for the project; `python -m ruff check
--fix .` (from the root) fixes the safe ones.
"""
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[2]   # the repository: mo2mo_ros/test/ -> ..


def test_ruff_check_passes():
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', str(ROOT)],
                            cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, (f'ruff check found problems (exit {result.returncode}):\n'
                                    f'{result.stdout}{result.stderr}')

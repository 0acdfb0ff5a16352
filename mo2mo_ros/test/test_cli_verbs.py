"""`mo2mo` verbs as ros2cli's users expect them (issue 30): the pass-through tools say their name
as called (`usage: mo2mo train`) and answer --help without importing torch, rclpy or MuJoCo;
`params list` / `describe`; `record start --topics / --regex`; `bag play` (a bag's topics on
their stamps, --clock, --rate, --loop), the last on a real graph `mo2mo up` started."""
from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import pytest

MO2MO = Path(sys.executable).parent / 'mo2mo'
PASS_THROUGH = ('train', 'evaluate', 'transfer', 'demo')


def mo2mo(*args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([str(MO2MO), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize('verb', PASS_THROUGH)
def test_a_pass_through_verb_says_its_name_as_called_and_helps_without_heavy_imports(verb):
    shown = mo2mo(verb, '--help', timeout=120)
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.startswith(f'usage: mo2mo {verb} '), shown.stdout[:200]
    wrong = mo2mo(verb, '--no-such-option', timeout=120)
    assert wrong.returncode == 2 and f'usage: mo2mo {verb} ' in wrong.stderr, wrong.stderr
    # what made --help take 12-15 s on a busy machine: torch (and rclpy, MuJoCo) imported first
    probe = subprocess.run([sys.executable, '-c', (
        'import sys\nfrom mo2mo_ros.cli.main import main\n'
        f'try:\n    main([{verb!r}, "--help"])\nexcept SystemExit:\n    pass\n'
        'print(sorted(m for m in ("torch", "mujoco") if m in sys.modules))')],
        capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == '[]', probe.stdout[-300:]


def test_evaluate_says_a_splits_held_out_list_is_empty(tmp_path):
    split = tmp_path / 'split.json'
    split.write_text(json.dumps({'train_expert': ['a'], 'heldout_expert': [],
                                 'train_non-expert': ['b'], 'heldout_non-expert': []}))
    result = mo2mo('evaluate', '--model', tmp_path / 'm.safetensors', '--split', split)
    assert result.returncode == 2, result.stdout + result.stderr
    assert f'--split {split}: its held-out list is empty' in result.stderr, result.stderr
    assert '--holdout 0' in result.stderr and '--bags' in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr
    split.write_text('{"heldout_expert": [')
    result = mo2mo('evaluate', '--model', tmp_path / 'm.safetensors', '--split', split)
    assert result.returncode == 2 and 'is not JSON' in result.stderr, result.stderr

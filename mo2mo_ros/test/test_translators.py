"""The translators' seam (translators/base.py): a translator file is loaded by what it is, a new
kind is one class plus its registration, and a file of no known kind (or no file at all) is
refused with the file named and the kinds listed. Real files: a GAN checkpoint trained here in
seconds, an expert hand fitted on recorded-like trials, a kind this test adds."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from mo2mo_ros.translators.gan.config import load_config
from mo2mo_ros.translators.gan.trainer import train
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.paths import file_sha256
from mo2mo_ros.translators import (TRANSLATORS, Loaded, MotionTranslator, TranslatorKind, kind_of,
                                   load_translator, register_translator)
from mo2mo_ros.translators.expert_hand import ExpertHand

from synthetic_strokes import demonstrations
from test_expert_hand import RATE, trials

torch.set_num_threads(1)
SMALL = dict(window=64, train_window_step=16, translate_window_step=16, ngf=8, ndf=8,
             unet_levels=4, n_layers_d=2, batch_size=8, lr=1e-3, epochs=1, epochs_decay=0,
             device='cpu')


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp('translators')
    experts, non_experts = demonstrations(n_expert=2, n_non_expert=2, expert_s=1.6, seed=0)
    gan = train(experts, non_experts, load_config(overrides=SMALL), root / 'gan',
                progress=False).checkpoint_path
    hand = ExpertHand.fit(trials('ju', 'expert', (1, 2)), trials('ju', 'non_expert', (21, 22)),
                          RATE).save(root / 'expert_hand.json')
    return {'root': root, 'gan': gan, 'hand': hand, 'synthetic': non_experts[-1]}


def test_each_file_is_loaded_as_the_kind_it_is(files):
    gan = load_translator(files['gan'])
    assert gan.kind == 'gan' and kind_of(files['gan']) is TRANSLATORS['gan']
    assert gan.sha256 == file_sha256(files['gan']) and gan.path == files['gan']
    assert isinstance(gan.translator, MotionTranslator)
    out = gan.translate(files['synthetic'])
    assert len(out) == len(files['synthetic']) and out.is_finite()

    hand = load_translator(files['hand'])
    assert hand.kind == 'expert_hand' and isinstance(hand.translator, ExpertHand)
    assert hand.sha256 == file_sha256(files['hand']) and hand.rate_hz == RATE
    non_expert = trials('ju', 'non_expert', (23,))[0]
    out = hand.translate(non_expert)
    assert out.labels['timeline'] == 'expert' and out.is_finite()
    # the name given: loaded as that kind, or refused as not one
    assert load_translator(files['hand'], kind='expert_hand').kind == 'expert_hand'
    with pytest.raises(ValueError, match='not a readable safetensors'):
        load_translator(files['hand'], kind='gan')
    with pytest.raises(ValueError, match="unknown translator kind 'pix2pix'.*gan.*expert_hand"):
        load_translator(files['gan'], kind='pix2pix')


def test_a_request_beyond_the_bounds_is_refused_by_the_kinds_check(files):
    gan = load_translator(files['gan'])
    long = Motion(np.array([0.0, 30_000.0]), np.zeros((2, 3)), np.zeros((2, 3)))   # 8 h 20 min
    for loaded in (gan, load_translator(files['hand'])):
        with pytest.raises(ValueError, match='samples'):
            loaded.check(long)
        loaded.check(files['synthetic'])   # an ordinary trial passes


def test_what_is_no_translator_file_is_refused_naming_the_file_and_the_kinds(files, tmp_path):
    text = tmp_path / 'notes.json'
    text.write_text(json.dumps({'format': 'something else'}))
    with pytest.raises(ValueError, match=r'notes\.json is no translator file.*gan \(.*expert_hand'):
        load_translator(text)
    with pytest.raises(FileNotFoundError, match='no translator file at'):
        load_translator(tmp_path / 'missing.json')
    with pytest.raises(ValueError, match='a folder'):
        load_translator(tmp_path)
    with pytest.raises(ValueError, match='a character device'):
        load_translator('/dev/zero')
    fifo = tmp_path / 'pipe'
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match='a named pipe'):   # checked before an open blocks
        load_translator(fifo)
    torn = tmp_path / 'torn.json'
    torn.write_text(files['hand'].read_text()[:200])
    with pytest.raises(ValueError, match='torn.json'):
        load_translator(torn)
    assert files['hand'].read_text().startswith('{"format"')   # the original untouched


class Mirror:
    """A translator a user adds: the input mirrored in x about its start (one class)."""

    def __init__(self, gain: float):
        self.gain = gain

    def translate(self, motion: Motion) -> Motion:
        position = motion.position.copy()
        position[:, 0] = position[0, 0] - self.gain * (position[:, 0] - position[0, 0])
        return Motion(motion.t, position, motion.force, dict(motion.labels))


MAGIC = b'MIRROR/1\n'


def load_mirror(path, **options) -> Loaded:
    gain = float(path.read_bytes()[len(MAGIC):])
    return Loaded('mirror', Mirror(gain), path, '', 100.0, 0.1, 100)


def test_a_new_kind_is_one_class_and_its_registration(files, tmp_path):
    kind = TranslatorKind('mirror', 'a test file', lambda head: head.startswith(MAGIC), load_mirror)
    register_translator(kind)
    try:
        with pytest.raises(ValueError, match='registered already'):
            register_translator(kind)
        path = tmp_path / 'my.mirror'
        path.write_bytes(MAGIC + b'1.0')
        loaded = load_translator(path)
        assert loaded.kind == 'mirror' and loaded.sha256 == file_sha256(path)
        motion = files['synthetic']
        out = loaded.translate(motion)
        np.testing.assert_allclose(out.position[:, 0] - motion.position[0, 0],
                                   motion.position[0, 0] - motion.position[:, 0])
        (tmp_path / 'x.bin').write_bytes(b'\x00' * 16)
        with pytest.raises(ValueError, match=r'x\.bin is no translator file.*mirror \(a test file\)'):
            load_translator(tmp_path / 'x.bin')
    finally:
        TRANSLATORS.pop('mirror', None)


def test_train_fits_an_expert_hand_from_bags_without_torch(tmp_path):
    """`mo2mo train --translator expert_hand` on recorded bags: the split as for the GAN, the
    model saved where the node loads it from, torch never imported (a subprocess: this test
    process has it)."""
    from mo2mo_ros.bags import write_motion
    bags = tmp_path / 'bags'
    for skill, seeds in (('expert', (1, 2, 3)), ('non_expert', (21, 22, 23))):
        for m in trials('ju', skill, seeds):
            write_motion(bags / f'{skill}_{m.labels["trial"]}', m, custom_data={
                'skill': skill.replace('_', '-'), 'task': 'ju', 'trial': str(m.labels['trial'])})
    code = ('import sys; from mo2mo_ros.tools.train import main; rc = main(sys.argv[1:]); '
            "assert 'torch' not in sys.modules, 'torch imported'; sys.exit(rc)")
    run = subprocess.run([sys.executable, '-c', code, '--bags', str(bags),   # the default kind
                          '--output-dir', str(tmp_path / 'out')],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert 'expert_hand fitted on 2 expert and 2 non-expert trials' in run.stdout, run.stdout
    loaded = load_translator(tmp_path / 'out' / 'expert_hand.json')
    assert loaded.kind == 'expert_hand'
    held_out = json.loads((tmp_path / 'out' / 'split.json').read_text())['heldout_expert']
    assert len(held_out) == 1 and held_out[0].endswith('expert_3')
    run = subprocess.run([sys.executable, '-m', 'mo2mo_ros.tools.train', '--bags', str(bags),
                          '--translator', 'pix2pix'], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "invalid choice: 'pix2pix'" in run.stderr, run.stderr
    run = subprocess.run([sys.executable, '-m', 'mo2mo_ros.tools.train', '--bags', str(bags),
                          '--epochs', '3'], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and '--epochs train(s) the GAN' in run.stderr and \
        '--translator gan' in run.stderr, run.stderr

"""`mo2mo bag recover` never loses a byte (issue 29, item 1).

A real 3,000-message bag (the project's writer, the recorder's topics) whose first 8 bytes were
zeroed is recovered in full: the recovered bag, read back by independent readers (rosbags and
the mcap library), holds every message as written, and the damaged original is kept beside it
byte for byte. A file named precious.mcap that is not MCAP is refused (exit 1, one line saying
why) and every file of its folder is left byte for byte; so is a bag from which 0 messages can
be recovered (a failure, exit 1), with no temporary file left behind.
"""
import hashlib
from pathlib import Path
import subprocess
import sys

import numpy as np
from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import Reader

from mo2mo_ros.cli.main import main as mo2mo_main
from mo2mo_ros.bags import (ROBOT_STATE_TYPE, BagWriter, decode_robot_state,
                            encode_robot_state, qos_profile)

MO2MO = Path(sys.executable).parent / 'mo2mo'
TOPICS = ('/motion/leader', '/motion/follower')
N = 3000                     # messages in all: 1,500 per topic, 1.5 s at 1 kHz


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def folder_state(folder: Path) -> dict[str, str]:
    """{name: sha256} of every file in the folder (what a refusal must leave as it was)."""
    return {p.name: sha256(p) for p in sorted(folder.iterdir())}


def write_bag(path: Path) -> dict[str, list[tuple[int, np.ndarray]]]:
    """N RobotState messages over TOPICS, written as the recorder writes them (several chunks);
    returns what was written: {topic: [(stamp_ns, 9 values)]}."""
    sent = {topic: [] for topic in TOPICS}
    start = 1_700_000_000_000_000_000
    with BagWriter(path, custom_data={'skill': 'expert', 'task': 'ei', 'trial': 1}) as bag:
        for topic in TOPICS:
            bag.add_topic(topic, ROBOT_STATE_TYPE, [qos_profile()])
        for i in range(N // len(TOPICS)):
            stamp = start + i * 1_000_000
            for k, topic in enumerate(TOPICS):
                values = np.array([1e-5 * i, -2e-5 * i, 0.01 + k, 0.01, 0.0, -0.02 * k,
                                   0.1 * k, -0.2, 1.5 + 1e-3 * i])
                bag.write(topic, encode_robot_state(stamp, values[:3], values[3:6], values[6:],
                                                    frame_id=topic.split('/')[-1]),
                          stamp + 1000, stamp, i)
                sent[topic].append((stamp, values))
    return sent


def read_with_rosbags(path: Path) -> dict[str, list[tuple[int, np.ndarray]]]:
    got = {}
    with Reader(path) as reader:
        for connection, _timestamp, raw in reader.messages():
            got.setdefault(connection.topic, []).append(decode_robot_state(raw))
    return got


def read_with_mcap(path: Path) -> dict[str, int]:
    counts = {}
    for mcap_file in sorted(path.glob('*.mcap')):
        with open(mcap_file, 'rb') as stream:
            for _schema, channel, _message in make_reader(stream, validate_crcs=True
                                                          ).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def test_a_bag_whose_first_8_bytes_were_zeroed_is_recovered_whole_and_kept(tmp_path, capsys):
    bag = tmp_path / 'zeroed'
    sent = write_bag(bag)
    mcap_file, = bag.glob('*.mcap')
    data = bytearray(mcap_file.read_bytes())
    data[:8] = bytes(8)
    mcap_file.write_bytes(data)
    before = folder_state(bag)
    with pytest.raises(Exception):       # the readers refuse it as it is
        read_with_rosbags(bag)

    assert mo2mo_main(['bag', 'recover', str(bag)]) == 0
    out = capsys.readouterr().out
    assert f'{N} messages' in out and f'{mcap_file.name}.orig' in out, out

    # the damaged original kept byte for byte; metadata.yaml (the writer closed the bag) the same
    assert sha256(bag / f'{mcap_file.name}.orig') == before[mcap_file.name]
    assert sha256(bag / 'metadata.yaml') == before['metadata.yaml']
    assert sorted(p.name for p in bag.iterdir()) == sorted([*before, f'{mcap_file.name}.orig'])
    # what the recovered bag holds, read back by two independent readers: every message
    assert read_with_mcap(bag) == {topic: N // len(TOPICS) for topic in TOPICS}
    got = read_with_rosbags(bag)
    assert set(got) == set(TOPICS)
    for topic in TOPICS:
        assert [s for s, _ in got[topic]] == [s for s, _ in sent[topic]]
        np.testing.assert_array_equal(np.array([v for _, v in got[topic]]),
                                      np.array([v for _, v in sent[topic]]))
    # a second run finds a complete bag: nothing rebuilt, nothing more kept
    after = folder_state(bag)
    assert mo2mo_main(['bag', 'recover', str(bag)]) == 0
    assert folder_state(bag) == after


def test_precious_mcap_that_is_not_mcap_is_refused_and_left_byte_for_byte(tmp_path):
    folder = tmp_path / 'precious'
    folder.mkdir()
    rng = np.random.default_rng(29)
    (folder / 'precious.mcap').write_bytes(b'my thesis, chapter 3\n' + rng.bytes(400_000))
    (folder / 'notes.txt').write_text('not a bag either\n')
    before = folder_state(folder)
    for target in (folder, folder / 'precious.mcap'):   # the folder, and the file itself
        result = subprocess.run([str(MO2MO), 'bag', 'recover', str(target)], capture_output=True,
                                text=True, timeout=120)
        assert result.returncode == 1, (result.stdout, result.stderr)
        line, = result.stderr.strip().splitlines()          # one line, no traceback
        assert line.startswith('mo2mo bag: '), line
        assert ('not an MCAP file' if target == folder else 'is a file') in result.stderr
        assert 'nothing' in result.stderr and 'changed' in result.stderr, result.stderr
        assert 'recovered' not in result.stdout
        assert folder_state(folder) == before     # no byte changed, no file added


def test_a_bag_with_no_message_to_recover_fails_and_is_left_byte_for_byte(tmp_path, capsys):
    bag = tmp_path / 'gone'
    write_bag(bag)
    mcap_file, = bag.glob('*.mcap')
    data = mcap_file.read_bytes()
    with open(mcap_file, 'rb') as stream:      # everything after the header record zeroed:
        first_chunk = make_reader(stream).get_summary().chunk_indexes[0].chunk_start_offset
    mcap_file.write_bytes(data[:first_chunk] + bytes(len(data) - first_chunk))   # MCAP, no data
    before = folder_state(bag)
    assert mo2mo_main(['bag', 'recover', str(bag)]) == 1
    err = capsys.readouterr().err
    assert 'recovered 0 messages' in err and 'nothing was changed' in err, err
    assert folder_state(bag) == before          # nothing replaced, no .recovering left

"""recorder: records demonstrations as rosbag2 MCAP bags (serialized CDR as received).

    ros2 run mo2mo_ros recorder --ros-args --params-file config/recorder.yaml
    # then: ~/start (mo2mo_msgs/srv/StartRecording), ~/stop (mo2mo_msgs/srv/StopRecording)
    # ~/stop with `until` (clients: the time they ask) stops once what was published before it
    # has arrived, as a recorder behind a fast loop would otherwise cut the bag's tail
    # ~/abandon (StopRecording, the same fields): stop a recording whose trial did not end (its
    # client was interrupted): the bag is labelled cut short (custom_data complete: "false",
    # interrupted: <why>; bags.cut_short_reason), so that no reader takes it for a trial

A thin node over mo2mo_ros.bags. Why it takes messages itself instead of through an
executor callback: an rclpy executor costs ~80 us per callback, which caps a Python recorder near
12 k msg/s on these machines; a dedicated thread that waits on its own wait set and drains each
ready subscription with take_message() handles more than 30 k msg/s. The recording subscriptions
therefore belong to a callback group that no executor runs (the node's services and timers stay
on the executor as usual), and the bag is written by a further thread (bags' BagRecording) so
that neither waits for the disk.

Topics: `topics` (exact names) and/or `topic_regex`, minus `exclude_regex`; a periodic graph scan
subscribes to matching topics as they appear. The three may be set while running and apply from
the next ~/start: a recording keeps the selection it started with (so `mo2mo record start
--topics ... / --regex ...` sets them, calls ~/start, and sets them back: StartRecording has no
field for a per-recording choice). Subscription QoS adapts to the publishers' offers as
rosbag2 does (reliable / transient_local only if every publisher offers it), with the depth of
`queue_depth`; `qos_overrides_path` is a YAML file in rosbag2's --qos-profile-overrides-path form.
Drops are never silent: per topic it counts messages received, written, dropped by a full writer
queue, and gaps in the publisher's sequence numbers (a lower bound of what DDS lost, counted on
topics with a single publisher).

A bag cut short is labelled so (complete: "false", interrupted: <why>): stopped through
~/abandon, or the recorder shut down (SIGINT, SIGTERM) while a recording that ~/start began was
running (one started by start_on_launch ends at shutdown: that is its stop). bags'
bag_is_complete says False for it, train and evaluate skip it.

~/start refuses, saying why: a recording already running, a bag that exists, a bag_name that
is not one plain folder name (letters, digits, _ . -: no '/', no newline), an output_dir inside
another bag's folder (a bag in a bag), and custom labels that are the request's own fields
(skill, task, trial: set those fields), the recorder's own (complete, interrupted), or given
twice.

Parameters are described and range-checked (parameters() below): queue_depth <= 0, a
flush_period <= 0, a compression it does not know, a bad regex, ... stop the node with a message
naming the parameter. output_dir, compression, the split limits, flush_period and max_queue may
be set while running and apply from the next ~/start; disk_warn_mb at once; the others are
read-only.

/diagnostics (nodes/diagnostics.py), 'recorder: recording', once a second on the steady clock:
recording or idle, the bag (the current one, or the last one when idle) and its messages
received / written / dropped, the write rate, the writer queue, the free disk space of
output_dir. WARN: new drops (a full writer queue), free space below disk_warn_mb. ERROR: the
writer failed (a full disk, an I/O error), or a ~/start could not create the bag for such a
reason, until the next ~/start succeeds.
"""
from __future__ import annotations

import importlib
import math
import re
import socket
import shutil
import threading
import time
import traceback
from datetime import datetime
from pathlib import Path

import rclpy
import yaml
from rclpy.callback_groups import CallbackGroup
from rclpy.executors import ExternalShutdownException
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from mo2mo_msgs.srv import StartRecording, StopRecording
from mo2mo_ros.bags import (COMPLETE_LABEL, COMPRESSIONS, INTERRUPTED_LABEL, METADATA_FILE,
                            BagRecording, RecordingSummary, cut_short_labels, qos_profile,
                            type_description_hash)
from mo2mo_ros.core.names import (COMMAND, HAND_WRENCH, JOINT_STATES, ROBOT_DESCRIPTION, STATE, motion_topic,
                                   robot_topic)
from mo2mo_ros.nodes.common import check_graph_free, report_start_failure
from mo2mo_ros.tools import claims
from mo2mo_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics, Report
from mo2mo_ros.nodes.params import Param, declare_parameters, valid_regex

#: Relative names are the recorder's namespace's (its robot pair's: -r __ns:=/pair2 records
#: /pair2/leader/state); /clock, /tf and /tf_static are global. TF and the robots' descriptions
#: make the bag alone show both robots moving (Foxglove's 3D panel, RViz over a bag replay).
DEFAULT_TOPICS = [robot_topic('leader', STATE), robot_topic('follower', STATE),
                  robot_topic('leader', COMMAND), robot_topic('follower', COMMAND),
                  robot_topic('leader', HAND_WRENCH), motion_topic('leader'),
                  motion_topic('follower'), motion_topic('virtual_leader'), '/clock',
                  '/tf', '/tf_static', robot_topic('leader', ROBOT_DESCRIPTION),
                  robot_topic('follower', ROBOT_DESCRIPTION),
                  # sensor_msgs/JointState, as ROS tools (rqt_plot, PlotJuggler) read a robot
                  robot_topic('leader', JOINT_STATES), robot_topic('follower', JOINT_STATES)]
_BAG_NAME = re.compile(r'[A-Za-z0-9_][A-Za-z0-9_.\-]*')  # fullmatch: 'ok\n' is refused


def _bag_name_check(value: str) -> str | None:
    if value and not _BAG_NAME.fullmatch(value):
        return 'allowed \'\' (demo_<date>-<time>) or letters, digits, _ . - (not starting with . or -)'
    return None


#: StartRecording's own label fields: a custom label of the same name would silently replace
#: the request's (a custom `skill` turned an expert recording into whatever it said)
REQUEST_LABELS = ('skill', 'task', 'trial')
#: The recorder's own labels: a bag cut short says so (~/abandon, a shutdown mid-recording)
OWN_LABELS = (COMPLETE_LABEL, INTERRUPTED_LABEL)
#: why a recording that ~/start began and the recorder's shutdown ended is cut short
SHUTDOWN_CUT = 'the recorder shut down before ~/stop'
#: why one that ~/abandon ended is
ABANDONED_CUT = 'stopped by ~/abandon before its trial ended (its client was interrupted)'


def _custom_labels_problem(labels) -> str | None:
    """Why a ~/start request's custom labels (KeyValue[]) are refused, or None."""
    keys = [kv.key for kv in labels]
    taken = sorted({key for key in keys if key in REQUEST_LABELS})
    if taken:
        return (f'custom label(s) {taken} are fields of the request: set '
                f'{", ".join(taken)} of StartRecording itself, not in labels')
    own = sorted({key for key in keys if key in OWN_LABELS})
    if own:
        return (f'custom label(s) {own} are the recorder\'s own: it sets them on a bag cut '
                'short (~/abandon); leave them out')
    twice = sorted({key for key in keys if keys.count(key) > 1})
    if twice:
        return f'custom label(s) {twice} given more than once'
    return None


def _bag_above(path: Path) -> Path | None:
    """The nearest existing folder at or above path that is a bag (holds metadata.yaml), if any:
    a new bag there would be written inside another bag's folder."""
    for folder in (path, *path.parents):
        if (folder / METADATA_FILE).is_file():
            return folder
    return None


def _labels_check(items) -> str | None:
    bad = [item for item in items if item and '=' not in item]
    return f'items {bad} are not key=value' if bad else None


def _topics_check(items) -> str | None:
    bad = [item for item in items if item and (item.startswith('~') or item.endswith('/')
                                               or '//' in item or ' ' in item)]
    return (f'{bad} are not topic names (absolute /..., or relative to the namespace)'
            if bad else None)


def parameters() -> list[Param]:
    positive = dict(low=0.0, low_open=True)
    return [
        Param('output_dir', '~/mo2mo_bags', 'bags are <output_dir>/<bag_name>/ (applies from the '
              'next ~/start)', live=True),
        Param('topics', list(DEFAULT_TOPICS), "exact topic names recorded as they appear ('' "
              'items are ignored; applies from the next ~/start)', check=_topics_check, live=True),
        Param('topic_regex', '', "also record topics fully matching this ('' = none; applies "
              'from the next ~/start)', check=valid_regex, live=True),
        Param('exclude_regex', '', "never record topics fully matching this ('' = none; applies "
              'from the next ~/start)', check=valid_regex, live=True),
        Param('start_on_launch', False, 'record at once into bag_name, labels from custom_data'),
        Param('bag_name', '', "bag of start_on_launch; '' = demo_<date>-<time>", check=_bag_name_check),
        Param('custom_data', [''], "'key=value' labels for start_on_launch (skill, task, trial)",
              check=_labels_check),
        Param('compression', 'none', 'MCAP chunk compression (applies from the next ~/start)',
              choices=tuple(sorted(COMPRESSIONS)), live=True),
        Param('max_bag_duration', 0.0, 'split into <name>_N.mcap files this long; 0 = never (applies '
              'from the next ~/start)', 's', low=0.0, live=True),
        Param('max_bag_size', 0, 'split by size; 0 = never (applies from the next ~/start)', 'bytes',
              low=0, live=True),
        Param('flush_period', 0.5, 'chunks reach the file this often: a SIGKILL loses about this '
              '(applies from the next ~/start)', 's', live=True, **positive),
        Param('queue_depth', 10000, 'subscription history depth', 'messages', low=1),
        Param('max_queue', 1_000_000, 'writer queue; beyond it messages are counted as dropped '
              '(applies from the next ~/start)', 'messages', low=1, live=True),
        Param('graph_scan_period', 0.5, 'discovery of new matching topics this often', 's', **positive),
        Param('status_period', 5.0, 'progress log this often while recording', 's', **positive),
        Param('disk_warn_mb', 1024, '/diagnostics warns when output_dir has less free disk space '
              'than this; 0 = never', 'MB', low=0, live=True),
        Param('qos_overrides_path', '', 'YAML {topic: {reliability: ..., durability: ..., depth: ...}} '
              "('' = none)"),
    ]


def _total(counts: dict[str, int]) -> int:
    return sum(dict(counts).values())  # a copy: other threads add topics meanwhile


class _TakenByRecorderThread(CallbackGroup):
    """Never executed by an executor: the recorder's take thread serves these subscriptions."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def offered_qos(endpoint_qos: QoSProfile) -> dict:
    """An rclpy QoS profile in rosbag2's metadata form."""
    def name(policy) -> str:
        return policy.name.lower()
    return qos_profile(
        history=name(endpoint_qos.history), depth=endpoint_qos.depth,
        reliability=name(endpoint_qos.reliability), durability=name(endpoint_qos.durability),
        deadline_ns=endpoint_qos.deadline.nanoseconds,
        lifespan_ns=endpoint_qos.lifespan.nanoseconds,
        liveliness=name(endpoint_qos.liveliness),
        liveliness_lease_duration_ns=endpoint_qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=endpoint_qos.avoid_ros_namespace_conventions)


def message_class(type_name: str):
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


#: ~/stop with `until`: topics with fewer messages (a latched description, static transforms) are
#: not waited for; [s] the wait when the request gives no timeout, and the longest it may ask
TAIL_MIN_MESSAGES = 10
DEFAULT_TAIL_TIMEOUT = 5.0
MAX_TAIL_TIMEOUT = 60.0


def _tail_report(short) -> str:
    return (f'; stopped before a message published after the stop request arrived on: '
            f'{", ".join(short)}' if short else '')


def _cut_report(cut_short: str) -> str:
    return f'; labelled cut short ({COMPLETE_LABEL}: false): {cut_short}' if cut_short else ''


class _TopicTap:
    """One recorded topic: its subscription and the counters of its sequence-number check."""

    __slots__ = ('name', 'type', 'subscription', 'last_sequence', 'sequence_gaps',
                 'single_publisher', 'count', 'last_source_ns')

    def __init__(self, name, type_name, subscription):
        self.name, self.type, self.subscription = name, type_name, subscription
        self.last_sequence = None
        self.sequence_gaps = 0
        self.single_publisher = True
        self.count = 0              # messages taken
        self.last_source_ns = 0     # [ns] the last one's DDS source timestamp


class RecorderNode(Node):

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop('node_name', 'recorder'), **kwargs)
        values = declare_parameters(self, parameters(), apply={
            'output_dir': lambda node, value: setattr(node, 'output_dir', Path(value).expanduser()),
            'compression': 'compression', 'max_bag_duration': 'max_bag_duration',
            'max_bag_size': 'max_bag_size', 'flush_period': 'flush_period',
            'max_queue': 'max_queue', 'disk_warn_mb': 'disk_warn_mb',
            'topics': lambda node, value: node._select(topics=value),
            'topic_regex': lambda node, value: node._select(topic_regex=value),
            'exclude_regex': lambda node, value: node._select(exclude_regex=value)})
        self.output_dir = Path(values['output_dir']).expanduser()
        # as the graph names them: relative ones in the recorder's namespace (and its remaps)
        self.topics = [self.resolve_topic_name(t) for t in values['topics'] if t]
        self.topic_regex = values['topic_regex']
        self.exclude_regex = values['exclude_regex']
        start_on_launch = values['start_on_launch']
        bag_name = values['bag_name']
        custom_data = values['custom_data']  # 'key=value' items, as --custom-data
        self.compression = values['compression']
        self.max_bag_duration = values['max_bag_duration']   # [s], 0 = no split
        self.max_bag_size = values['max_bag_size']           # [bytes], 0 = no split
        self.flush_period = values['flush_period']           # [s] of data a SIGKILL loses
        self.queue_depth = values['queue_depth']             # subscription history depth
        self.max_queue = values['max_queue']                 # writer queue [messages]
        self.graph_scan_period = values['graph_scan_period']  # [s]
        self.status_period = values['status_period']          # [s] log while recording
        self.disk_warn_mb = values['disk_warn_mb']            # [MB] /diagnostics WARN below
        qos_overrides_path = values['qos_overrides_path']

        self._include = re.compile(self.topic_regex) if self.topic_regex else None
        self._exclude = re.compile(self.exclude_regex) if self.exclude_regex else None
        # what the running recording records: the selection at its ~/start
        self._selection = (self.topics, self._include, self._exclude)
        self.qos_overrides = self._load_qos_overrides(qos_overrides_path)
        self._use_sim_time = self.get_parameter('use_sim_time').value

        self._lock = threading.Lock()          # recording state (services, scan, stop)
        self._tap_lock = threading.Lock()      # held by the take thread while it uses handles
        self._tap_yield = threading.Event()    # asks the take thread to let go of _tap_lock
        self._taps: dict[str, _TopicTap] = {}
        self._unusable: dict[str, str] = {}    # topic -> why it is not recorded (warned once)
        self._recording: BagRecording | None = None
        self._recording_started = 0.0
        self._ends_with_stop = False           # begun by ~/start: a shutdown cuts it short
        self._bag: BagRecording | None = None   # the current or last recording
        self._earlier = (0, 0)                 # (written, dropped) of the bags before _bag
        self._start_error = ''                 # a ~/start that failed to write (until the next)
        self._running = True
        self._group = _TakenByRecorderThread()
        self._wake = GuardCondition(None, None, context=self.context)
        self._take_thread = threading.Thread(target=self._take_loop, name='recorder-take',
                                             daemon=True)
        self._take_thread.start()

        self.create_service(StartRecording, '~/start', self._on_start)
        self.create_service(StopRecording, '~/stop', self._on_stop)
        self.create_service(StopRecording, '~/abandon', self._on_abandon)
        self.create_timer(self.graph_scan_period, self._scan_graph)
        self.create_timer(self.status_period, self._log_status)
        # hardware: the machine whose disk it writes
        self.diagnostics = Diagnostics(self, 'recording', self.diagnose,
                                       hardware_id=socket.gethostname())
        selection = ', '.join(self.topics) + (f' + regex {self.topic_regex}'
                                              if self.topic_regex else '')
        self.get_logger().info(f'ready to record {selection} into {self.output_dir} '
                               f'(compression {self.compression}); services ~/start, ~/stop, '
                               '~/abandon')

        if start_on_launch:
            labels = dict(item.split('=', 1) for item in custom_data if '=' in item)
            ok, message, _ = self.start_recording(bag_name, labels, ends_with_stop=False)
            if not ok:
                raise RuntimeError(message)

    # -- configuration --------------------------------------------------------------------------
    def _load_qos_overrides(self, path: str) -> dict[str, dict]:
        if not path:
            return {}
        try:
            overrides = yaml.safe_load(Path(path).expanduser().read_text()) or {}
        except (OSError, yaml.YAMLError) as err:
            raise ValueError(f'cannot read qos_overrides_path {path}: {err}') from None
        if not isinstance(overrides, dict):
            raise ValueError(f'{path}: expected a mapping topic -> QoS policies')
        return overrides

    def _select(self, topics=None, topic_regex=None, exclude_regex=None) -> None:
        """A live change of the topic selection (checked already): from the next ~/start."""
        if topics is not None:
            self.topics = [self.resolve_topic_name(t) for t in topics if t]
        if topic_regex is not None:
            self.topic_regex = topic_regex
            self._include = re.compile(topic_regex) if topic_regex else None
        if exclude_regex is not None:
            self.exclude_regex = exclude_regex
            self._exclude = re.compile(exclude_regex) if exclude_regex else None

    def wants(self, topic: str) -> bool:
        """Whether the running recording records topic (its selection at ~/start)."""
        topics, include, exclude = self._selection
        if exclude and exclude.fullmatch(topic):
            return False
        return topic in topics or bool(include and include.fullmatch(topic))

    def _subscription_qos(self, topic: str, endpoints) -> QoSProfile:
        offers = [e.qos_profile for e in endpoints]
        reliable = bool(offers) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
        latched = bool(offers) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                       for q in offers)
        qos = QoSProfile(depth=self.queue_depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                         else DurabilityPolicy.VOLATILE)
        for policy, value in (self.qos_overrides.get(topic) or {}).items():
            if policy == 'depth':
                qos.depth = int(value)
            elif policy in ('history', 'reliability', 'durability'):
                enum = {'history': HistoryPolicy, 'reliability': ReliabilityPolicy,
                        'durability': DurabilityPolicy}[policy]
                setattr(qos, policy, enum[str(value).upper()])
        return qos

    # -- services -------------------------------------------------------------------------------
    def _on_start(self, request, response):
        labels = {'skill': request.skill, 'task': request.task}
        if request.trial >= 0:
            labels['trial'] = str(request.trial)
        labels = {k: v for k, v in labels.items() if v != ''}
        problem = _custom_labels_problem(request.labels)
        if problem:
            response.success, response.message = False, problem
            self.get_logger().error(f'~/start refused: {problem}')
            return response
        labels.update({kv.key: kv.value for kv in request.labels})
        try:
            response.success, response.message, response.bag_path = self.start_recording(
                request.bag_name, labels, ends_with_stop=True)
        except Exception as err:  # noqa: BLE001 - last resort: a request never kills the node
            response.success, response.message = False, self._failure('start', err)
        return response

    def _on_abandon(self, request, response):
        return self._on_stop(request, response, cut_short=ABANDONED_CUT)

    def _on_stop(self, request, response, cut_short: str = ''):
        try:
            until_ns = request.until.sec * 1_000_000_000 + request.until.nanosec
            timeout = request.timeout if request.timeout > 0 else DEFAULT_TAIL_TIMEOUT
            if not math.isfinite(timeout) or timeout > MAX_TAIL_TIMEOUT:
                response.success = False
                response.message = (f'timeout {request.timeout:g} s: at most '
                                    f'{MAX_TAIL_TIMEOUT:g} s (0 = {DEFAULT_TAIL_TIMEOUT:g} s)')
                return response
            short = self.wait_for_tail(until_ns, timeout) if until_ns else []
            summary = self.stop_recording(short, cut_short)
        except Exception as err:  # noqa: BLE001 - last resort: a request never kills the node
            response.success, response.message = False, self._failure('stop', err)
            return response
        if summary is None:
            response.success, response.message = False, 'not recording'
            return response
        response.success = not summary.error
        response.message = (summary.describe() + self._gap_report()
                            + self._missing_report(summary) + _tail_report(short)
                            + _cut_report(cut_short))
        response.bag_path = str(summary.bag_path)
        response.messages_received = summary.messages_received
        response.messages_written = summary.messages_written
        return response

    def _failure(self, what: str, err: Exception) -> str:
        self.get_logger().error(f'~/{what} failed:\n{traceback.format_exc()}')
        return f'{what} failed: {type(err).__name__}: {err}'

    def _log(self, warn: bool, text: str) -> None:
        # rclpy refuses one call site logging at two severities: one call site per severity
        if warn:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    # -- recording ------------------------------------------------------------------------------
    def start_recording(self, bag_name: str = '', labels: dict | None = None,
                        ends_with_stop: bool = True) -> tuple[bool, str, str]:
        """(success, message, bag_path). Refuses a running recording or an existing bag.
        ends_with_stop: a recording a ~/stop ends (a shutdown before it labels the bag cut
        short); False for start_on_launch, which the shutdown ends."""
        with self._lock:
            if self._recording is not None:
                return False, f'already recording into {self._recording.path}', ''
            bag_name = bag_name or datetime.now().strftime('demo_%Y_%m_%d-%H_%M_%S')
            if not _BAG_NAME.fullmatch(bag_name):
                return False, (f'invalid bag_name {bag_name!r}: letters, digits, _ . - only '
                               '(a folder name under output_dir)'), ''
            path = self.output_dir / bag_name
            inside = _bag_above(self.output_dir.absolute())
            if inside is not None:
                return False, (f'output_dir {self.output_dir} is inside the bag {inside}: a new '
                               'bag there would be written into that bag\'s folder (set '
                               'output_dir to a folder that is not a bag)'), ''
            try:
                recording = BagRecording(
                    path, flush_period_s=self.flush_period, max_queue=self.max_queue,
                    compression=self.compression, max_bag_duration_s=self.max_bag_duration,
                    max_bag_size_bytes=self.max_bag_size, custom_data=labels or {})
            except (OSError, ValueError) as err:
                self.get_logger().error(str(err))
                if isinstance(err, OSError) and not isinstance(err, FileExistsError):
                    self._start_error = f'{type(err).__name__}: {err}'  # could not write
                return False, str(err), str(path)
            if self._bag is not None:
                written, dropped = self._earlier
                self._earlier = (written + _total(self._bag.written),
                                 dropped + _total(self._bag.dropped))
            self._recording, self._bag, self._start_error = recording, recording, ''
            self._selection = (list(self.topics), self._include, self._exclude)
            self._recording_started = time.monotonic()
            self._ends_with_stop = ends_with_stop
            self._unusable.clear()
        self._scan_graph()  # subscribe now to what exists, rather than at the next scan
        self._wait_for_matches(timeout=1.0)
        topics = ', '.join(sorted(self._taps)) or 'none yet'
        self.get_logger().info(f'recording {path} (topics: {topics})')
        return True, f'recording into {path} (topics: {topics})', str(path)

    def wait_for_tail(self, until_ns: int, timeout: float) -> list[str]:
        """Wait (blocking this callback; the take thread goes on) until every topic being
        sampled (TAIL_MIN_MESSAGES or more taken) has taken a message published at or after
        until_ns, or timeout s; returns the topics still short of it. DDS delivers a reliable
        writer's samples in order, so what was published before until_ns is then in the bag or
        lost for good (counted as sequence gaps)."""
        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                taps = list(self._taps.values()) if self._recording is not None else []
            short = sorted(t.name for t in taps
                           if t.count >= TAIL_MIN_MESSAGES and t.last_source_ns < until_ns)
            if not short or time.monotonic() >= deadline:
                return short
            time.sleep(0.005)

    def stop_recording(self, short: list[str] = (), cut_short: str = '') -> RecordingSummary | None:
        """Close the bag; short: topics that had not reached the stop's `until` (said);
        cut_short: why its trial did not end (the bag is labelled so: cut_short_labels)."""
        with self._lock:
            recording, self._recording = self._recording, None
            if recording is None:
                return None
            if cut_short:   # a new dict: a split writing the metadata meanwhile reads the old
                recording.writer.custom_data = {**recording.writer.custom_data,
                                                **cut_short_labels(cut_short)}
            taps = list(self._taps.values())
            with self._paused_take_thread():  # the take thread holds no handle meanwhile
                self._taps = {}
                for tap in taps:
                    try:
                        self.destroy_subscription(tap.subscription)
                    except Exception:  # noqa: BLE001 - context already shut down (SIGINT)
                        pass
        self._last_taps = taps
        summary = recording.close()
        self._log(bool(summary.messages_dropped or summary.error or short or cut_short),
                  'stopped: ' + summary.describe() + self._gap_report()
                  + self._missing_report(summary) + _tail_report(short) + _cut_report(cut_short))
        return summary

    def _missing_report(self, summary) -> str:
        missing = [t for t in self._selection[0] if t not in summary.received]
        unusable = [f'{t} ({why})' for t, why in sorted(self._unusable.items())]
        return ((f'; never published: {", ".join(missing)}' if missing else '')
                + (f'; not recordable: {", ".join(unusable)}' if unusable else ''))

    def _gap_report(self) -> str:
        gaps = {t.name: t.sequence_gaps for t in getattr(self, '_last_taps', [])
                if t.sequence_gaps}
        if not gaps:
            return ''
        return '; lost before reception (sequence gaps): ' + ', '.join(
            f'{k}: {v}' for k, v in sorted(gaps.items()))

    def _wait_for_matches(self, timeout: float) -> None:
        """Give DDS a moment to match the new subscriptions with the publishers already there,
        so that a demonstration started by service is recorded from its first message."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            taps = list(self._taps.values())
            if all(t.subscription.get_publisher_count() >= self.count_publishers(t.name)
                   for t in taps):
                return
            time.sleep(0.01)

    def _scan_graph(self) -> None:
        with self._lock:
            recording = self._recording
            if recording is None:
                return
            for topic, types in self.get_topic_names_and_types():
                if topic in self._taps or topic in self._unusable or not self.wants(topic):
                    continue
                self._add_topic(recording, topic, types)
            for tap in self._taps.values():
                tap.single_publisher = self.count_publishers(tap.name) <= 1

    def _add_topic(self, recording, topic: str, types: list[str]) -> None:
        if len(types) != 1:
            self._unusable[topic] = f'several types {types}'
            self.get_logger().warning(f'not recording {topic}: it has several types {types}')
            return
        type_name = types[0]
        try:
            msg_class = message_class(type_name)
            endpoints = self.get_publishers_info_by_topic(topic)
            offers = [offered_qos(e.qos_profile) for e in endpoints]
            type_hash = type_description_hash(type_name) or (
                str(endpoints[0].topic_type_hash) if endpoints else '')
            recording.add_topic(topic, type_name, offers, type_hash)
        except (ImportError, AttributeError, ValueError) as err:
            self._unusable[topic] = str(err)
            self.get_logger().warning(f'not recording {topic} ({type_name}): {err}')
            return
        subscription = self.create_subscription(
            msg_class, topic, lambda _: None, self._subscription_qos(topic, endpoints),
            raw=True, callback_group=self._group)
        with self._paused_take_thread():
            self._taps[topic] = _TopicTap(topic, type_name, subscription)

    # -- the take thread ------------------------------------------------------------------------
    class _Paused:
        def __init__(self, node):
            self.node = node

        def __enter__(self):
            self.node._tap_yield.set()
            self.node._wake.trigger()
            self.node._tap_lock.acquire()

        def __exit__(self, *exc):
            self.node._tap_lock.release()
            self.node._tap_yield.clear()
            self.node._wake.trigger()

    def _paused_take_thread(self):
        return RecorderNode._Paused(self)

    def _take_loop(self) -> None:
        """Wait on the recording subscriptions, drain each ready one, queue the bytes."""
        wait_set = None
        size = -1
        while self._running:
            if self._tap_yield.is_set():
                time.sleep(0.001)
                continue
            with self._tap_lock:
                taps = list(self._taps.values())
                recording = self._recording
                try:
                    if len(taps) != size:
                        size = len(taps)
                        wait_set = _rclpy.WaitSet(size, 1, 0, 0, 0, 0, self.context.handle)
                    wait_set.clear_entities()
                    for tap in taps:
                        wait_set.add_subscription(tap.subscription.handle)
                    wait_set.add_guard_condition(self._wake.handle)
                    wait_set.wait(200_000_000)
                    ready = wait_set.get_ready_entities('subscription')
                except Exception:  # noqa: BLE001 - context shut down under us: we are done
                    if not self.context.ok():
                        return
                    time.sleep(0.01)
                    continue
                if not ready or recording is None:
                    continue
                for tap in taps:
                    if tap.subscription.handle.pointer in ready:
                        self._drain(tap, recording)

    def _drain(self, tap: _TopicTap, recording) -> None:
        take = tap.subscription.handle.take_message
        msg_type = tap.subscription.msg_type
        put = recording.put
        clock = self.get_clock() if self._use_sim_time else None
        while True:
            try:
                taken = take(msg_type, True)
            except Exception:  # noqa: BLE001 - subscription destroyed meanwhile
                return
            if taken is None:
                return
            data, info = taken
            sequence = info.get('publication_sequence_number') or 0
            if tap.single_publisher and tap.last_sequence is not None \
                    and sequence > tap.last_sequence + 1:
                tap.sequence_gaps += sequence - tap.last_sequence - 1
            tap.last_sequence = sequence
            tap.count += 1
            tap.last_source_ns = info['source_timestamp']
            # log time as rosbag2: reception (ROS time under use_sim_time); publish: source stamp
            received = clock.now().nanoseconds if clock else info['received_timestamp']
            put(tap.name, data, received, info['source_timestamp'], sequence)

    def _log_status(self) -> None:
        recording = self._recording
        if recording is None:
            return
        dropped = sum(recording.dropped.values())
        self._log(bool(dropped or recording.error),
                  f'{recording.path.name}: {time.monotonic() - self._recording_started:.0f} s, '
                  f'{sum(recording.received.values())} received, '
                  f'{sum(recording.written.values())} written, {recording.queued} queued, '
                  f'{dropped} dropped' + (f'; writer failed: {recording.error}'
                                          if recording.error else ''))

    def diagnose(self, report: Report) -> None:
        """The /diagnostics status (once a second)."""
        with self._lock:
            recording, bag, start_error = self._recording, self._bag, self._start_error
            earlier_written, earlier_dropped = self._earlier
            topics = len(self._taps)
        report.add('state', 'recording' if recording else 'idle')
        report.add('bag', bag.path.name if bag else '')
        written = _total(bag.written) if bag else 0
        dropped = _total(bag.dropped) if bag else 0
        report.add('messages received', _total(bag.received) if bag else 0)
        report.add('messages written', written)
        report.add('messages dropped', dropped)
        report.rate('write rate [msg/s]', earlier_written + written)
        report.add('writer queue', bag.queued if recording else 0)
        report.add('topics recorded', topics)
        if recording:
            report.flag(OK, f'recording {recording.path.name} '
                        f'({time.monotonic() - self._recording_started:.0f} s)')
        else:
            report.flag(OK, 'idle')
        if n := report.new('dropped, all bags', earlier_dropped + dropped, show=False):
            if not (bag and bag.error):
                report.flag(WARN, f'{n} messages dropped: writer queue full (max_queue '
                            f'{bag.max_queue if bag else self.max_queue})')
        self._diagnose_disk(report)
        if start_error:
            report.flag(ERROR, f'~/start could not write the bag: {start_error}')
        elif bag and bag.error:
            report.flag(ERROR, f'writer failed: {bag.error} (what reached the bag is kept: once '
                        f'the disk has room, run: bag_recover {bag.path})')

    def _diagnose_disk(self, report: Report) -> None:
        folder = self.output_dir
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent  # output_dir is made by the first ~/start
        try:
            free_mb = shutil.disk_usage(folder).free / 1e6
        except OSError as err:
            report.add('free disk [MB]', '')
            report.flag(WARN, f'free disk space of {self.output_dir} unknown: {err}')
            return
        report.add('free disk [MB]', f'{free_mb:.0f}')
        if free_mb < self.disk_warn_mb:
            report.flag(WARN, f'low disk space: {free_mb:.0f} MB free in {self.output_dir} '
                        f'(disk_warn_mb {self.disk_warn_mb})')

    def close(self) -> None:
        """Close the bag (if recording) and stop the take thread; safe to call twice."""
        try:
            # a trial ~/start began and no ~/stop ended did not end: its bag says so
            self.stop_recording(cut_short=SHUTDOWN_CUT if self._ends_with_stop else '')
        finally:
            self._running = False
            try:
                self._wake.trigger()
            except Exception:  # noqa: BLE001 - context already shut down
                pass
            self._take_thread.join(timeout=2.0)

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None):
    started_at = time.monotonic()
    rclpy.init(args=args)
    node = None
    process_claims = claims.Claims()
    try:
        try:
            node = RecorderNode()
            # one graph per domain and namespace, as run_node's nodes (nodes/common.py)
            check_graph_free([node], started_at, process_claims)
        except Exception as error:  # noqa: BLE001 - a refused start: said, then exit 1
            if node is not None:     # refused by the graph: what it opened is closed
                node.close()
                node.destroy_node()
                node = None
            report_start_failure(error)
            raise SystemExit(1) from None
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()  # SIGINT / SIGTERM: the bag is closed with its index and metadata
            node.destroy_node()
        rclpy.try_shutdown()
        process_claims.release()


if __name__ == '__main__':
    main()

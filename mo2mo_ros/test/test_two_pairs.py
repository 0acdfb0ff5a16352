"""Several robot pairs in one graph. The robot loop composed twice in one process, in the root
namespace and in /pair2 (its follower without /clock), writes two characters at the same time:
each pair's /motion/leader is its own operator's writing, and no endpoint of one pair is in the
other's topics. A pair started in /pair2 as users start it (motion_copy_system --no-clock
--ros-args -r __ns:=/pair2, or one process per node) lives there whole."""
import numpy as np
import pytest
from rclpy.action import ActionClient, get_action_server_names_and_types_by_node

from mo2mo_msgs.action import WriteCharacter
from mo2mo_msgs.msg import RobotState
from mo2mo_msgs.srv import SetMode
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.operator.features import contact_segments
from mo2mo_ros.core.paths import config_dir
from mo2mo_ros.core.names import COMMAND, HAND_WRENCH, STATE, motion_topic, robot_topic
from mo2mo_ros.nodes.motion_copy_system import COMPONENTS, compose, pair_namespace
from mo2mo_ros.testing import GraphWatch, wait_until
from mo2mo_ros.tools.processes import NodeProcess

# namespace -> (character, seed): different strokes, so that a pair writing the other's shows
PAIRS = {'/': ('ju', 1), '/pair2': ('dai', 2)}
# one of each for the whole system; /tf and /tf_static are one tree whose frames carry the
# pair's namespace (<ns>/base_link ...), as robot_state_publisher's frame_prefix does
GLOBAL = {'/clock', '/rosout', '/parameter_events', '/diagnostics', '/tf', '/tf_static'}


def name(namespace: str, relative: str) -> str:
    return namespace.rstrip('/') + '/' + relative


def pair_of(fully_qualified: str) -> str:
    """The pair a node namespace or a topic belongs to."""
    return '/pair2' if fully_qualified == '/pair2' or fully_qualified.startswith('/pair2/') else '/'


class MotionLog:
    """/motion/leader and /motion/follower of one pair: position and force by stamp."""

    def __init__(self, probe, namespace):
        self.rows = {role: {} for role in ('leader', 'follower')}
        for role in self.rows:
            probe.create_subscription(RobotState, name(namespace, motion_topic(role)),
                                      lambda m, role=role: self._keep(role, m), 10000)

    def _keep(self, role, msg):
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.rows[role][stamp] = np.concatenate([msg.position, msg.external_force])

    def motion(self, role, start_ns, end_ns) -> Motion:
        kept = dict(self.rows[role])   # a copy: the probe's executor thread keeps adding rows
        stamps = np.array(sorted(s for s in kept if start_ns <= s <= end_ns))
        rows = np.array([kept[s] for s in stamps])
        return Motion(stamps * 1e-9, rows[:, :3], rows[:, 3:])


# A busy machine may starve the loop for a second ("lockstep stalled" warnings, which GraphWatch
# fails on): these waits hold on its conditions alone.
def wait_ready(watch, alive=lambda: None, timeout=60.0):
    wait_until(lambda: alive() or watch.ready, timeout, what=f'ready on {watch.status_topic}')


def result_of(future, timeout, what):
    wait_until(future.done, timeout, what=what)
    return future.result()


def topics(probe, node: str, namespace: str) -> set:
    return ({t for t, _ in probe.get_publisher_names_and_types_by_node(node, namespace)}
            | {t for t, _ in probe.get_subscriber_names_and_types_by_node(node, namespace)})


def outside_its_pair(probe, node: str, namespace: str) -> set:
    """The topics (but the global ones), services and actions of a node not in its pair's
    namespace."""
    names = (topics(probe, node, namespace) - GLOBAL) | {
        s for s, _ in probe.get_service_names_and_types_by_node(node, namespace)} | {
        a for a, _ in get_action_server_names_and_types_by_node(probe, node, namespace)}
    return {n for n in names if pair_of(n) != pair_of(namespace)}


def distance_mm(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Each point's distance in x-y to the nearest point of path [mm]."""
    d = np.linalg.norm(points[:, None, :2] - path[None, ::5, :2], axis=2)
    return d.min(axis=1) * 1e3


def test_two_pairs_write_at_once_each_its_own_character_without_cross_talk(ros):
    nodes = {}
    for namespace in PAIRS:   # the second pair's follower leaves /clock to the first's
        clock = {} if namespace == '/' else {'follower': {'publish_clock': False}}
        nodes[namespace] = ros.add_nodes(compose(ros.context, namespace=namespace, overrides=clock))
    probe = ros.node('two_pairs_probe')
    watches = {ns: GraphWatch(probe, ns) for ns in PAIRS}
    paths = {ns: MotionLog(probe, ns) for ns in PAIRS}
    writers = {ns: ActionClient(probe, WriteCharacter, name(ns, 'operator/write')) for ns in PAIRS}
    for ns in PAIRS:
        wait_ready(watches[ns])
        assert writers[ns].wait_for_server(timeout_sec=30)

    # every topic, service and action of a pair's nodes is in the pair's namespace
    for pair in nodes.values():
        for node in pair:
            where = (node.get_name(), node.get_namespace())
            assert not outside_its_pair(probe, *where), where
    assert {n for n, _ in get_action_server_names_and_types_by_node(
        probe, 'bilateral_controller', '/pair2')} == {'/pair2/bilateral_controller/replay'}
    assert probe.count_publishers('/clock') == 1
    assert [i.node_namespace for i in probe.get_publishers_info_by_topic('/clock')] == ['/follower']

    # both write at once (each result waited for on its pair's loop time: GraphWatch.wait)
    watches = {ns: GraphWatch(probe, namespace=ns) for ns in PAIRS}
    handles = {ns: writers[ns].send_goal_async(WriteCharacter.Goal(character=c, skill='expert',
                                                                   seed=seed))
               for ns, (c, seed) in PAIRS.items()}
    handles = {ns: result_of(future, 30, f'{ns} goal response') for ns, future in handles.items()}
    assert all(h.accepted for h in handles.values())
    operators = {ns: nodes[ns][-1] for ns in PAIRS}
    wait_until(lambda: all(o.plan is not None for o in operators.values()), 30,
               what='both operators writing at once')
    plans = {ns: o.plan for ns, o in operators.items()}   # what each pair's operator planned
    results = {ns: watches[ns].wait(h.get_result_async(), 180, f'{ns} write result').result
               for ns, h in handles.items()}
    for ns, result in results.items():
        assert result.success, (ns, result.message)
        assert result.duration == plans[ns].duration

    for ns, (character, _) in PAIRS.items():
        plan, operator = plans[ns], operators[ns]
        assert plan.character == character
        start = operator.plan_start_ns
        end = start + int(plan.duration * 1e9)
        leader = paths[ns].motion('leader', start, end)
        follower = paths[ns].motion('follower', start, end)
        # every period of the writing reached the probe
        assert len(leader.t) == len(follower.t) == len(plan.t), (ns, len(leader.t), len(plan.t))
        assert np.array_equal(leader.t, follower.t)
        # the strokes: the paper pushes the follower up once per planned stroke
        strokes = contact_segments(follower, contact_threshold_n=0.3)
        assert len(strokes) == len(plan.strokes), (ns, strokes)
        # the saved leader path while on the paper: its own plan's (it lags the hand by a few
        # mm at most), far from the other pair's (measured: 0.3-1.1 mm median, 1.5-2.4 mm 95 %,
        # the other plan 24-33 mm away)
        down = np.concatenate([leader.position[a:b] for a, b in strokes])
        planned = plan.position[plan.pen_down]
        other = next(p for n, p in plans.items() if n != ns)
        own = np.median(distance_mm(down, planned)), np.percentile(distance_mm(planned, down), 95)
        foreign = distance_mm(other.position[other.pen_down], down).max()
        print(f'{ns}: {character}, {len(strokes)} strokes; the path {own[0]:.2f} mm (median) from '
              f'its plan, the plan {own[1]:.2f} mm (95 %) from the path; the other plan up to '
              f'{foreign:.1f} mm away')
        assert own[0] < 2.0 and own[1] < 4.0, own
        assert foreign > 10.0, foreign

    # no cross-talk: each pair's loop topics have the pair's endpoints only (but the probe's)
    loop = ([robot_topic(r, t) for r in ('leader', 'follower') for t in (STATE, COMMAND)]
            + [robot_topic('leader', HAND_WRENCH)]
            + [motion_topic(m) for m in ('leader', 'follower', 'virtual_leader')])
    for ns in PAIRS:
        for topic in (name(ns, relative) for relative in loop):
            endpoints = [e for e in (probe.get_publishers_info_by_topic(topic)
                                     + probe.get_subscriptions_info_by_topic(topic))
                         if e.node_name != probe.get_name()]
            assert endpoints and {pair_of(e.node_namespace) for e in endpoints} == {ns}, topic
        subscribers = {(e.node_name, e.node_namespace)
                       for e in probe.get_subscriptions_info_by_topic(name(ns, 'leader/state'))}
        assert subscribers == {('bilateral_controller', ns), ('operator', ns)}, subscribers


@pytest.mark.parametrize('layout', ['composed', 'separate'])
def test_a_pair_started_in_a_namespace_lives_there_whole(ros, layout, tmp_path):
    """`motion_copy_system --no-clock --ros-args -r __ns:=/pair2`, or each executable with
    `-r __ns:=/pair2[/leader|/follower]` and the shipped parameters files (keyed /**/<node>: any
    namespace): its nodes, services and loop are under /pair2, and it publishes no /clock."""
    probe = ros.node('namespace_probe')
    watch = GraphWatch(probe, '/pair2')
    if layout == 'composed':
        specs = [('motion_copy_system', ['-r', '__ns:=/pair2'], ['--no-clock'])]
    else:
        specs = [(executable, ['-r', f'__ns:={pair_namespace("/pair2", namespace)}',
                               '--params-file', str(config_dir() / file_name)]
                  + (['-p', 'publish_clock:=false'] if component == 'follower' else []), [])
                 for (component, _, file_name, namespace), executable in zip(
                     COMPONENTS, ('sim_robot', 'sim_robot', 'bilateral_controller', 'operator'))]
    processes = [NodeProcess(exe, ros_args, tmp_path / f'{i}_{exe}.log', args=args)
                 for i, (exe, ros_args, args) in enumerate(specs)]

    def alive():
        for p in processes:
            if not p.alive():
                raise RuntimeError(f'{p.name} exited {p.process.returncode}:\n{p.log_tail()}')
    try:
        wait_ready(watch, alive)
        expected = {('sim_robot', '/pair2/leader'), ('sim_robot', '/pair2/follower'),
                    ('bilateral_controller', '/pair2'), ('operator', '/pair2')}
        wait_until(lambda: expected <= set(probe.get_node_names_and_namespaces()), 30,
                   what=f'the nodes {sorted(expected)}')
        answer = ros.call(probe.create_client(SetMode, '/pair2/bilateral_controller/set_mode'),
                          SetMode.Request(mode='idle'))
        assert answer.success and answer.mode == 'idle', answer.message
        wait_until(lambda: watch.status.mode == 'idle', 10, what='/pair2 idle')
        # once the follower's joint_states is seen, a /clock publisher would have been too (it
        # is created before, and DDS announces endpoints in order, reliably); the leader takes
        # the hand (its role from its file)
        wait_until(lambda: '/pair2/follower/joint_states' in topics(probe, 'sim_robot',
                                                                    '/pair2/follower')
                   and '/pair2/leader/hand_wrench' in topics(probe, 'sim_robot', '/pair2/leader'),
                   30, what="the sims' endpoints")
        for node in expected:
            assert not outside_its_pair(probe, *node), node
        assert probe.count_publishers('/clock') == 0
    finally:
        codes = [p.stop(timeout=20) for p in processes]
    assert codes == [0] * len(processes), [p.log_tail() for p in processes]

"""sim_robot: one MuJoCo-simulated brush robot, driven only through ROS like a hardware driver.

Topics (relative names: run it in the /leader or /follower namespace, or remap):
  state       mo2mo_msgs/RobotState      published every control period
  command     mo2mo_msgs/RobotCommand    actuator force, subscribed
  hand_wrench geometry_msgs/WrenchStamped operator's hand force (leader), subscribed
  /clock      rosgraph_msgs/Clock        published in lockstep when publish_clock is true
  joint_states    sensor_msgs/JointState         the state as standard interfaces (below)
  external_wrench geometry_msgs/WrenchStamped     the state's external force (below)
  /diagnostics    diagnostic_msgs/DiagnosticArray once a second (below)
  robot_description std_msgs/String         the installed URDF, latched (below)
  /tf, /tf_static   tf2_msgs/TFMessage      the robot's frames, prefixed '<namespace>/' (below)
Services: ~/reset (std_srvs/Trigger), ~/pause (std_srvs/SetBool), ~/step (mo2mo_msgs/StepSimulation)

Lockstep: the state for period k (stamped t_k) is published, then physics advances one control
period only when the inputs named in lockstep_inputs, stamped t_k, have arrived; inputs stamped
otherwise (lost, duplicated, late) are ignored, and the state is re-announced after
republish_period until its inputs arrive, so a lost message costs one re-announcement; further
re-announcements of the same state back off, and never come faster than the loop's own recent
period allows (core/reannounce.py; counted on /diagnostics). A loop
that does not advance for stall_timeout logs "lockstep stalled" naming the input it waits for.
The simulation is the clock. Real-time: a wall timer steps physics each period with the latest inputs; inputs
older than command_timeout are replaced by zero force, as a drive's watchdog would.

Inputs are not trusted, as a drive would not: a command or hand wrench with a NaN or infinite
component is that period's input replaced by zero force (in lockstep it still counts as the
period's input, so the loop never stalls on it), with a throttled warning; the command is clamped
to the actuators' limit (the model's ctrlrange). The hand wrench is a force sensor's reading, and
max_hand_force is that sensor's range per axis: a reading beyond it is a fault, not a force to act
on, and is treated as a NaN is (zero force instead, counted, a throttled warning). Clamping it
instead applied max_hand_force: a 1e9 N reading drove the leader into its end stop at 2 m/s.
A state that is not finite is never published (an error is logged instead). ~/step refuses more
than max_step_periods periods, so the node never blocks for minutes.

Sensors as on hardware: the published state is what the robot's sensors read, sampled once per
control period (robot_model.SensorConfig): position from a linear encoder (encoder_resolution
quantisation of the position plus encoder_noise white noise), velocity as its backward difference
over the period, external_force from a force sensor with force_noise white noise. The noise is
seeded by sensor_seed (default 1 for the leader, 2 for the follower: runs repeat exactly, the two
robots' noise is independent); a re-announced state repeats its period's reading. ideal_sensors
true publishes the ground truth instead (the simulator's exact state and contact force).

Standard interfaces, for RViz, robot_state_publisher, Foxglove and PlotJuggler: each period's
state is also sent once (not re-announced: tf2 refuses a repeated stamp; again after ~/reset),
with the same stamp and values, as a JointState (joints x, y, z of the MJCF
and of urdf/brush_robot.urdf: position and velocity as in the state, effort the actuator force
the motors applied over the period that ended at the stamp) and a WrenchStamped of its
external_force (torque zero: a point force at the tip) in the tool frame '<namespace>/tip' (the
URDF's tip link, prefixed with the namespace, e.g. leader/tip, as robot_state_publisher's
frame_prefix leader/ names it; axes those of base_link: the gantry does not rotate). Each is
built and sent only while it has a subscriber.

TF, as robot_state_publisher with frame_prefix '<namespace>/' would send it from the URDF (so a
robot_state_publisher is not needed, and must not run beside it): robot_description is the
installed urdf/brush_robot.urdf (latched: transient_local, depth 1), its link names prefixed as
the frames are unless description_prefixed is false; /tf_static (latched) holds
world_frame -> <namespace>/base_link at base_position (where the robot stands; the leader
beside the follower by default) and the URDF's fixed joints (z_carriage -> tip); /tf the moving
joints x, y, z (base_link -> x_carriage -> y_carriage -> z_carriage) at the state's position,
every tf_divisor-th period, stamped with that state's stamp (sim time), while /tf has a
subscriber. The chain world -> <namespace>/tip is base_position + the state's position. A loop
owner (robot_loop, driven) sends the same /tf with the states it publishes (tf_message()).

Diagnostics (nodes/diagnostics.py), '<namespace>/sim_robot: lockstep loop' (or 'real-time
loop'): periods/s, real-time factor, the counts of non-finite inputs (ERROR in the second they
happen), hand forces beyond the sensor's range (ERROR, likewise), clamped commands (WARN: the
actuator force saturated) and non-finite states (ERROR); WARN while the lockstep is stalled,
while a real-time command has timed out or a real-time loop runs below 90 % of real time.

Parameters (parameters() below; `ros2 param describe` shows each with its unit and range) are
checked at start: a value out of range (a negative paper stiffness, a home outside the joint
ranges, ...) stops the node with a message naming it. All are read-only (a change needs a
restart) except command_timeout, stall_timeout, max_hand_force and max_step_periods, which apply
at once when set within their range.
"""
from __future__ import annotations

from array import array
import math
import threading
import time

from geometry_msgs.msg import TransformStamped, WrenchStamped
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from tf2_msgs.msg import TFMessage

from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_msgs.srv import StepSimulation
from mo2mo_ros.core.motion import CONTROL_PERIOD
from mo2mo_ros.robots.frames import robot_frames
from mo2mo_ros.core.names import (COMMAND, EXTERNAL_WRENCH, HAND_WRENCH, JOINT_STATES, POSITION_AXES,
                                   ROBOT_DESCRIPTION, STATE)
from mo2mo_ros.core.paths import urdf_path
from mo2mo_ros.core.reannounce import Reannouncer
from mo2mo_ros.robots.registry import MUJOCO, make_robot
from mo2mo_ros.robots.robot_model import HOME, PaperContact, SensorConfig, joint_ranges
from mo2mo_ros.robots.urdf import BASE_LINK, TOOL_FRAME, prefixed
from mo2mo_ros.nodes.common import (CONTROL_QOS, LATCHED_QOS, SAMPLE_QOS, STEADY_CLOCK, TF_QOS,
                                    TF_STATIC_QOS, ReusedClock, ReusedRobotState, run_node,
                                    time_to_ns)
from mo2mo_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics, Report
from mo2mo_ros.nodes.params import Param, ParameterError, declare_parameters


#: [N] ceiling of max_hand_force (the hand force sensor's range): a human hand on a brush robot
#: pushes a few N, and the actuators' own limit is 60 N
MAX_HAND_FORCE_CEILING = 100.0
#: [s] the longest a lockstep state waits between re-announcements while unanswered (they back
#: off from republish_period: core/reannounce.py)
REANNOUNCE_CEILING_S = 0.25

#: [m] default base_position by role: side by side on the desk, the leader 0.3 m beside the
#: follower in y (their workspaces are 0.24 m wide), not both at the world origin
BASE_POSITIONS = {'leader': (0.0, 0.3, 0.0), 'follower': (0.0, 0.0, 0.0)}
#: [m] bound of each base_position element
MAX_BASE_OFFSET = 10.0
#: a tf2 frame id: no leading '/', no spaces
FRAME_PATTERN = r'[A-Za-z0-9_][A-Za-z0-9_./\-]*'

ROLE = Param('role', 'follower', 'which robot this is: the leader takes the hand wrench, the '
             'follower writes on the paper', choices=('leader', 'follower'))


def parameters(role: str) -> list[Param]:
    """The parameters of a sim_robot of this role (some defaults differ by role)."""
    leader = role == 'leader'
    (x_low, x_high), (y_low, y_high), (z_low, z_high) = joint_ranges()
    positive = dict(low=0.0, low_open=True)
    return [
        Param('sync_mode', 'lockstep', 'lockstep: physics advances one control period when the '
              "period's inputs arrive; realtime: a wall timer steps it",
              choices=('lockstep', 'realtime')),
        Param('control_period', CONTROL_PERIOD, 'control period: a whole number of physics steps; '
              'the one parameter of the loop (config/control_period.yaml), the controller reads '
              'it too', 's', high=1.0, **positive),
        Param('command_timeout', 0.05, 'an input older than this is replaced by zero force '
              '(realtime: commands and hand; lockstep: an unsynchronised hand)', 's', live=True,
              **positive),
        Param('publish_clock', not leader, "publish /clock from this robot's simulation time"),
        Param('lockstep_inputs', ['command', 'hand'] if leader else ['command'],
              'inputs each lockstep period waits for (hand: the leader only)',
              choices=('command', 'hand')),
        Param('home', list(HOME), 'brush tip position x, y, z at start and at ~/reset', 'm',
              length=3, low=(x_low, y_low, z_low), high=(x_high, y_high, z_high),
              elements=POSITION_AXES, allowed_note='the joint ranges of brush_robot.xml'),
        Param('paper_stiffness', 1000.0, 'paper contact stiffness: brush bristles + paper + desk '
              '(follower; modelled and tested 300..10000)', 'N/m', **positive),
        Param('paper_damping', 10.0, 'paper contact damping (follower)', 'N s/m', low=0.0),
        Param('paper_friction', 0.3, 'brush-on-paper sliding friction coefficient (follower)', '1',
              low=0.0),
        Param('republish_period', 0.02, 'lockstep: re-announce an unanswered state this often '
              '(wall time)', 's', **positive),
        Param('stall_timeout', 1.0, 'lockstep: warn when not advanced for this long (wall time)', 's',
              live=True, **positive),
        Param('start_paused', False, 'wait for ~/pause false (or ~/step) before the first period'),
        Param('encoder_resolution', 1e-6, 'linear encoder count; 0 = no quantisation', 'm', low=0.0),
        Param('encoder_noise', 0.2e-6, 'rms white noise added to the position before quantisation',
              'm', low=0.0),
        Param('force_noise', 0.02, 'rms white noise on each force sensor component', 'N', low=0.0),
        Param('sensor_seed', 1 if leader else 2, 'sensor noise seed, so that runs repeat exactly',
              low=0),
        Param('ideal_sensors', False, "publish the simulator's ground truth instead of what the "
              'sensors read'),
        Param('max_hand_force', 50.0, "per-axis range of the hand force sensor: a reading beyond it "
              'is a fault and that period gets zero hand force instead (as a NaN does); hard '
              f'ceiling {MAX_HAND_FORCE_CEILING:g} N', 'N', live=True, high=MAX_HAND_FORCE_CEILING,
              allowed_note='a writing hand pushes 1-5 N: a live set cannot make a 1e9 N reading '
              'a force to act on again', **positive),
        Param('max_step_periods', 100000, '~/step refuses more periods than this', 'periods', low=1,
              live=True),
        Param('base_position', list(BASE_POSITIONS[role]), "where the robot stands: the static "
              "transform world_frame -> <namespace>/base_link (the gantry's base, not rotated)", 'm',
              length=3, low=-MAX_BASE_OFFSET, high=MAX_BASE_OFFSET, elements=POSITION_AXES,
              allowed_note='a robot on a desk'),
        Param('world_frame', 'world', 'the fixed frame the robot stands in (the parent of '
              '<namespace>/base_link on /tf_static)', pattern=FRAME_PATTERN),
        Param('description_prefixed', True, "robot_description's link names carry the frame "
              "prefix '<namespace>/' as the TF frames do (viewers without a TF prefix setting, "
              'such as Foxglove\'s 3D panel, and tools that look links up in TF match them); '
              'false: the installed URDF unchanged (robot_state_publisher\'s frame_prefix '
              "convention: RViz's RobotModel with TF Prefix <namespace>)"),
        Param('tf_divisor', 10, "send the moving joints on /tf every this many periods (1: every "
              "state), stamped with that period's state", 'periods', low=1),
    ]


class SimRobotNode(Node):

    def __init__(self, driven: bool = False, **kwargs):
        """driven: a loop owner in this process (nodes/robot_loop.py) reads and writes
        self.robot directly, under self.lock, and publishes what it reads: no command or hand
        subscription, no stepping or re-announcing timer; the services and diagnostics stay."""
        super().__init__('sim_robot', **kwargs)
        self.driven = driven
        self.lock = threading.RLock()   # the services against a loop owner's thread
        self.role = declare_parameters(self, [ROLE])['role']
        values = declare_parameters(self, parameters(self.role), apply={
            'command_timeout': 'command_timeout', 'stall_timeout': 'stall_timeout',
            'max_hand_force': SimRobotNode.set_max_hand_force, 'max_step_periods': 'max_step_periods'})
        self.sync_mode = values['sync_mode']
        self.control_period = values['control_period']
        self.command_timeout = values['command_timeout']
        publish_clock = values['publish_clock']
        lockstep_inputs = values['lockstep_inputs']
        home = values['home']
        paper = PaperContact(stiffness=values['paper_stiffness'], damping=values['paper_damping'],
                             friction=values['paper_friction'])
        self.republish_period = values['republish_period']
        self.stall_timeout = values['stall_timeout']
        start_paused = values['start_paused']
        sensors = SensorConfig(encoder_resolution=values['encoder_resolution'],
                               encoder_noise=values['encoder_noise'],
                               force_noise=values['force_noise'], seed=values['sensor_seed'])
        ideal_sensors = values['ideal_sensors']
        self.max_step_periods = values['max_step_periods']

        # the robot itself (MuJoCo, input checks, sensors) is robots/' 'mujoco' kind, behind the
        # seam: this node only carries it over ROS (topics, lockstep, services, diagnostics)
        try:
            self.robot = make_robot(MUJOCO, self.role, self.control_period, home=home, paper=paper,
                                    sensors=None if ideal_sensors else sensors,
                                    max_hand_force=values['max_hand_force'])
        except ValueError as error:
            raise ParameterError(f'{self.get_fully_qualified_name()}: {error}') from None
        self.substeps = self.robot.substeps
        self.period_ns = self.robot.period_ns
        model = self.robot.model
        self.command_min, self.command_max = self.robot.command_min, self.robot.command_max
        self.frame_id = self.role
        self.needs_command = 'command' in lockstep_inputs
        self.needs_hand = 'hand' in lockstep_inputs and self.role == 'leader'

        self.paused = bool(start_paused)
        self.command = np.zeros(3)
        self.hand = np.zeros(3)
        self.command_stamp_ns = -1
        self.hand_stamp_ns = -1
        self.command_wall_time = -np.inf
        self.hand_wall_time = -np.inf
        self.last_command_seen_ns = None
        self.last_hand_seen_ns = None
        self.last_publish_wall = 0.0
        self.last_advance_wall = time.monotonic()
        # re-announcements back off while unanswered and never come faster than the loop runs
        self.reannounce = Reannouncer(self.republish_period,
                                      max(self.republish_period, REANNOUNCE_CEILING_S))
        self.advanced_once = False
        self.stall_reported = False
        self.timed_out = False

        self.state_pub = self.create_publisher(RobotState, STATE, SAMPLE_QOS)
        self.clock_pub = (self.create_publisher(Clock, '/clock', SAMPLE_QOS) if publish_clock
                          else None)
        self._state_msg = ReusedRobotState(self.frame_id)
        self._clock_msg = ReusedClock()
        # the state as standard interfaces (RViz, robot_state_publisher, plotting tools)
        self.joint_state_pub = self.create_publisher(JointState, JOINT_STATES, 10)
        self.wrench_pub = self.create_publisher(WrenchStamped, EXTERNAL_WRENCH, 10)
        self._joint_state = JointState(name=[model.joint(j).name for j in range(model.njnt)],
                                       position=[0.0] * model.njnt, velocity=[0.0] * model.njnt,
                                       effort=[0.0] * model.njnt)
        self._wrench = WrenchStamped()
        namespace = self.get_namespace().strip('/')
        self.frame_prefix = f'{namespace}/' if namespace else ''   # robot_state_publisher's
        model.site(TOOL_FRAME)   # the tool frame is the model's (KeyError otherwise)
        self._wrench.header.frame_id = self.frame_prefix + TOOL_FRAME
        self._standard_stamp = None   # the stamp they were last sent for
        self._start_tf(model, values)
        self.command_sub = None if driven else self.create_subscription(
            RobotCommand, COMMAND, self.on_command, CONTROL_QOS)
        self.hand_sub = (self.create_subscription(WrenchStamped, HAND_WRENCH, self.on_hand,
                                                  CONTROL_QOS)
                         if self.role == 'leader' and not driven else None)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.create_service(SetBool, '~/pause', self.on_pause)
        self.create_service(StepSimulation, '~/step', self.on_step)

        if driven:
            pass
        elif self.sync_mode == 'realtime':
            self.create_timer(self.control_period, self.realtime_tick)
        else:
            # Lockstep is driven by arriving inputs; this timer re-announces the current state
            # (late joiners, lost messages) and reports stalls, on the wall clock.
            self.create_timer(self.republish_period, self.republish_if_waiting,
                              clock=STEADY_CLOCK)
        loop = 'lockstep loop' if self.sync_mode == 'lockstep' else 'real-time loop'
        self.diagnostics = Diagnostics(self, loop, self.diagnose, hardware_id=self.role)
        self.publish_state()
        self.get_logger().info(
            f'{self.role} robot up: {self.sync_mode}, control period {self.control_period * 1e3:g} ms '
            f'({self.substeps} physics steps of {self.robot.timestep * 1e6:g} us), '
            f'paper {"%g N/m" % paper.stiffness if self.robot.with_paper else "none"}, sensors '
            + ('ideal (ground truth)' if ideal_sensors else
               f'{sensors.encoder_resolution * 1e6:g} um encoder, noise '
               f'{sensors.encoder_noise * 1e6:g} um / {sensors.force_noise:g} N, seed {sensors.seed}'))

    def set_max_hand_force(self, value: float) -> None:
        self.robot.set_max_hand_force(value)

    # the robot's clock and counters (robots/robot.py MujocoRobot), as this node's
    @property
    def stamp_ns(self) -> int:
        return self.robot.stamp_ns

    @property
    def max_hand_force(self) -> float:
        return self.robot.max_hand_force

    @property
    def hand_max(self) -> tuple[float, float, float]:
        """[N] per axis: the hand force sensor's range (max_hand_force)."""
        return (self.robot.max_hand_force,) * 3

    @property
    def rejected_inputs(self) -> int:
        """Non-finite inputs replaced by zero force."""
        return self.robot.rejected_inputs

    @property
    def out_of_range_inputs(self) -> int:
        """Hand forces beyond the sensor's range: zero force instead."""
        return self.robot.out_of_range_inputs

    @property
    def clamped_inputs(self) -> int:
        """Commands clamped to the actuator limit."""
        return self.robot.clamped_inputs

    @property
    def non_finite_states(self) -> int:
        """States not published."""
        return self.robot.non_finite_states

    # --- inputs ------------------------------------------------------------------------------

    def warn_input(self, problem: str, what: str, topic: str, values, stamp: int) -> None:
        """A throttled warning per kind of bad input (one call site each: rclpy throttles per
        call site, so a clamp does not hide a NaN)."""
        values = [float(v) for v in values]
        where = f'on {topic} (stamped {stamp * 1e-9:.3f} s)'
        if problem == 'not finite' and what == 'command':
            self.get_logger().warning(
                f'non-finite command {values} {where}: zero force instead '
                f'({self.rejected_inputs} non-finite inputs so far)', throttle_duration_sec=1.0)
        elif problem == 'not finite':
            self.get_logger().warning(
                f'non-finite {what} {values} {where}: zero force instead '
                f'({self.rejected_inputs} non-finite inputs so far)', throttle_duration_sec=1.0)
        elif problem == 'beyond range':
            self.get_logger().warning(
                f'{what} {values} {where} beyond the sensor range max_hand_force '
                f'{self.max_hand_force:g} N: a fault, zero force instead '
                f'({self.out_of_range_inputs} such readings so far)', throttle_duration_sec=1.0)
        else:
            self.get_logger().warning(
                f'command {values} {where} beyond the actuator limit '
                f'[{min(self.command_min):g}, {max(self.command_max):g}] N: clamped '
                f'({self.clamped_inputs} inputs clamped so far)', throttle_duration_sec=1.0)

    def on_command(self, msg: RobotCommand) -> None:
        stamp = time_to_ns(msg.header.stamp)
        self.last_command_seen_ns = stamp
        if self.sync_mode == 'lockstep' and stamp != self.stamp_ns:
            return  # for another period: a duplicate or a late one
        # for this period: a bad one is this period's input, made safe, so the loop goes on
        self.command, problem = self.robot.sanitized_command(msg.force)
        if problem:
            self.warn_input(problem, 'command', self.command_sub.topic_name, msg.force, stamp)
        self.command_stamp_ns = stamp
        self.command_wall_time = time.monotonic()
        if self.sync_mode == 'lockstep':
            self.try_lockstep()

    def on_hand(self, msg: WrenchStamped) -> None:
        stamp = time_to_ns(msg.header.stamp)
        self.last_hand_seen_ns = stamp
        if self.sync_mode == 'lockstep' and stamp != self.stamp_ns and self.needs_hand:
            return
        f = msg.wrench.force
        raw = (f.x, f.y, f.z)
        self.hand, problem = self.robot.sensed_hand(raw)
        if problem:
            self.warn_input(problem, 'hand force', self.hand_sub.topic_name, raw, stamp)
        self.hand_stamp_ns = stamp
        self.hand_wall_time = time.monotonic()
        if self.sync_mode == 'lockstep':
            self.try_lockstep()

    # --- stepping ----------------------------------------------------------------------------
    def try_lockstep(self) -> None:
        if self.paused:
            return
        if self.needs_command and self.command_stamp_ns != self.stamp_ns:
            return
        if self.needs_hand and self.hand_stamp_ns != self.stamp_ns:
            return
        self.advance(self.command, self.held_hand())

    def held_hand(self) -> np.ndarray:
        """The hand force, zero once it is stale (the operator let go)."""
        if self.role != 'leader':
            return np.zeros(3)
        if self.sync_mode == 'lockstep':
            fresh = self.needs_hand or self.stamp_ns - self.hand_stamp_ns <= self.command_timeout * 1e9
        else:
            fresh = time.monotonic() - self.hand_wall_time <= self.command_timeout
        return self.hand if fresh else np.zeros(3)

    def realtime_tick(self) -> None:
        if self.paused:
            return
        stale = time.monotonic() - self.command_wall_time > self.command_timeout
        if stale and not self.timed_out and np.isfinite(self.command_wall_time):
            self.get_logger().warning(
                f'no command for {self.command_timeout * 1e3:g} ms: actuators to zero force')
        self.timed_out = stale
        self.advance(np.zeros(3) if stale else self.command, self.held_hand())

    def advance(self, actuator_force, hand_force, periods: int = 1) -> None:
        self.robot.advance(actuator_force, hand_force, periods)
        self.publish_state()
        self.last_advance_wall = self.last_publish_wall
        self.reannounce.advanced(self.last_advance_wall)
        self.advanced_once = True
        if self.stall_reported:
            self.stall_reported = False
            self.get_logger().info(f'lockstep running again at t = {self.stamp_ns * 1e-9:.3f} s')

    def publish_state(self) -> None:
        # the sensors' reading of this period: reading it again (a re-announcement) draws nothing
        reading = self.robot.read()
        position, velocity, force = reading.position, reading.velocity, reading.external_force
        if not reading.finite:
            # never hand a NaN to the controller: it would be an actuator command next period
            self.get_logger().error(
                f'state at t = {self.stamp_ns * 1e-9:.3f} s is not finite (position '
                f'{position.tolist()}, velocity {velocity.tolist()}, external force '
                f'{force.tolist()}): not published; call ~/reset', throttle_duration_sec=1.0)
            self.last_publish_wall = time.monotonic()
            return
        self.state_pub.publish(self._state_msg.fill(self.stamp_ns, position, velocity, force))
        if self.stamp_ns != self._standard_stamp:
            self._standard_stamp = self.stamp_ns
            self.publish_standard(position, velocity, force)
        if self.clock_pub is not None:
            self.clock_pub.publish(self._clock_msg.fill(self.stamp_ns))
        self.last_publish_wall = time.monotonic()

    def _start_tf(self, model, values) -> None:
        """robot_description (latched, the installed URDF), the fixed frames on /tf_static
        (latched: world -> base_link where the robot stands, and the URDF's fixed joints) and the
        moving joints' transforms, sent on /tf by publish_standard."""
        path = urdf_path()
        try:
            description = path.read_text()
        except OSError as error:
            raise ParameterError(f'{self.get_fully_qualified_name()}: cannot read the robot '
                                 f'description {path}: {error}') from None
        self.tf_divisor = values['tf_divisor']
        self.world_frame = values['world_frame']
        self.base_position = values['base_position']
        self.description_pub = self.create_publisher(String, ROBOT_DESCRIPTION, LATCHED_QOS)
        if values['description_prefixed']:
            description = prefixed(description, self.frame_prefix)
        self.description_pub.publish(String(data=description))
        fixed, self.moving_frames = robot_frames(model)
        prefix = self.frame_prefix
        placement = TransformStamped()
        placement.header.frame_id, placement.child_frame_id = self.world_frame, prefix + BASE_LINK
        t = placement.transform.translation
        t.x, t.y, t.z = (float(v) for v in self.base_position)
        placement.transform.rotation.w = 1.0
        statics = [placement]
        for frame in fixed:
            statics.append(self._transform(prefix + frame.parent, prefix + frame.child,
                                           *frame.at(0.0)))
        self.tf_static_pub = self.create_publisher(TFMessage, '/tf_static', TF_STATIC_QOS)
        self.tf_static_pub.publish(TFMessage(transforms=statics))
        self.tf_pub = self.create_publisher(TFMessage, '/tf', TF_QOS)
        self._tf = TFMessage(transforms=[
            self._transform(prefix + f.parent, prefix + f.child, *f.at(0.0))
            for f in self.moving_frames])

    @staticmethod
    def _transform(parent, child, translation, rotation) -> TransformStamped:
        msg = TransformStamped()
        msg.header.frame_id, msg.child_frame_id = parent, child
        t, r = msg.transform.translation, msg.transform.rotation
        t.x, t.y, t.z = translation
        r.x, r.y, r.z, r.w = rotation
        return msg

    def tf_message(self, stamp_ns: int, position) -> TFMessage | None:
        """The moving joints at the state's position, stamped with the state's stamp, on every
        tf_divisor-th period (None on the others); one message, refilled."""
        if (stamp_ns // self.period_ns) % self.tf_divisor:
            return None
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        for frame, msg in zip(self.moving_frames, self._tf.transforms):
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            translation, rotation = frame.at(float(position[frame.joint]))
            t, r = msg.transform.translation, msg.transform.rotation
            t.x, t.y, t.z = translation
            r.x, r.y, r.z, r.w = rotation
        return self._tf

    def publish_tf(self, position) -> None:
        """tf_message() on /tf, while it has a subscriber."""
        if (self.stamp_ns // self.period_ns) % self.tf_divisor == 0 \
                and self.tf_pub.get_subscription_count():
            self.tf_pub.publish(self.tf_message(self.stamp_ns, position))

    def publish_standard(self, position, velocity, force) -> None:
        """The state as JointState, WrenchStamped and TF, each only while it has a subscriber."""
        self.publish_tf(position)
        if self.joint_state_pub.get_subscription_count():
            msg = self._joint_state
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.stamp_ns, 1_000_000_000)
            msg.position[:] = array('d', position.tolist())   # in place: cheaper than a setter
            msg.velocity[:] = array('d', velocity.tolist())
            msg.effort[:] = array('d', self.robot.applied_effort())   # per joint, geared
            self.joint_state_pub.publish(msg)
        if self.wrench_pub.get_subscription_count():
            msg = self._wrench
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.stamp_ns, 1_000_000_000)
            f = msg.wrench.force
            f.x, f.y, f.z = force.tolist()
            self.wrench_pub.publish(msg)

    def diagnose(self, report: Report) -> None:
        """The loop's /diagnostics status (once a second)."""
        report.add('sim time [s]', f'{self.stamp_ns * 1e-9:.6f}')
        rate = report.rate('periods/s', self.stamp_ns // self.period_ns)
        report.add('real-time factor', rate * self.control_period)
        if report.new('non-finite states', self.non_finite_states):
            report.flag(ERROR, 'state not finite: not published (call ~/reset)')
        if n := report.new('non-finite inputs', self.rejected_inputs):
            report.flag(ERROR, f'{n} non-finite inputs replaced by zero force')
        if n := report.new('hand force beyond sensor range', self.out_of_range_inputs):
            report.flag(ERROR, f'{n} hand force readings beyond max_hand_force replaced by zero force')
        if n := report.new('clamped inputs', self.clamped_inputs):
            report.flag(WARN, f'{n} commands clamped to the actuator limit')
        if self.paused:
            report.flag(OK, 'paused')
        elif self.driven:
            pass   # the loop owner reports its own timing (nodes/robot_loop.py)
        elif self.sync_mode == 'lockstep':
            if self.stall_reported:
                report.flag(WARN, f'lockstep stalled at t = {self.stamp_ns * 1e-9:.3f} s: waiting '
                            f'for {self.missing_inputs()}')
            elif not self.advanced_once:
                report.flag(OK, f'waiting for {self.missing_inputs()} to start')
        else:
            if self.timed_out and math.isfinite(self.command_wall_time):
                report.flag(WARN, f'no command for {self.command_timeout * 1e3:g} ms: zero force')
            if report.interval > 0 and rate < 0.9 / self.control_period:
                report.flag(WARN, f'behind real time: {rate:.0f} periods/s of '
                            f'{1 / self.control_period:.0f}')

    def republish_if_waiting(self) -> None:
        now = time.monotonic()
        if self.reannounce.due(now, self.last_publish_wall):
            self.publish_state()
            self.reannounce.announced()
        if self.paused:
            self.last_advance_wall = now  # a paused loop is not stalled
            return
        waited = now - self.last_advance_wall
        if waited < self.stall_timeout or self.stall_reported:
            return
        waiting_for = self.missing_inputs()
        if not self.advanced_once:
            # start-up: peers may still be discovering; say so, but it is not a stall yet
            self.get_logger().info(f'waiting for {waiting_for} to start the lockstep',
                                   throttle_duration_sec=5.0)
            return
        self.stall_reported = True
        self.get_logger().warning(
            f'lockstep stalled at t = {self.stamp_ns * 1e-9:.3f} s for {waited:.1f} s: '
            f'waiting for {waiting_for}')

    def missing_inputs(self) -> str:
        t = self.stamp_ns * 1e-9
        missing = []
        for needed, stamp, seen, sub in (
                (self.needs_command, self.command_stamp_ns, self.last_command_seen_ns, self.command_sub),
                (self.needs_hand, self.hand_stamp_ns, self.last_hand_seen_ns, self.hand_sub)):
            if needed and stamp != self.stamp_ns:
                last = 'nothing received' if seen is None else f'last received {seen * 1e-9:.3f} s'
                missing.append(f'{sub.topic_name} stamped {t:.3f} s ({last})')
        return ' and '.join(missing) or 'nothing (inputs complete)'

    # --- services ----------------------------------------------------------------------------
    def on_reset(self, request, response):
        with self.lock:
            return self._reset(response)

    def _reset(self, response):
        self.robot.reset()
        self.command[:] = 0.0
        self._standard_stamp = None   # the same stamp, a new state: send it
        self.publish_state()
        response.success = True
        response.message = f'{self.role} reset to home {self.robot.position.round(4).tolist()}'
        self.get_logger().info(response.message)
        return response

    def on_pause(self, request, response):
        with self.lock:
            return self._pause(request, response)

    def _pause(self, request, response):
        self.paused = bool(request.data)
        response.success = True
        response.message = 'paused' if self.paused else 'running'
        if not self.paused and self.sync_mode == 'lockstep' and not self.driven:
            self.try_lockstep()
        return response

    def on_step(self, request, response):
        with self.lock:
            return self._step(request, response)

    def _step(self, request, response):
        if not self.paused:
            response.success = False
            response.message = 'step needs a paused simulation (call ~/pause first)'
            return response
        if request.periods > self.max_step_periods:
            response.success = False
            response.message = (f'step of {request.periods} periods refused: at most '
                                f'{self.max_step_periods} per call (parameter max_step_periods)')
            self.get_logger().warning(response.message)
            return response
        self.advance(self.command, self.held_hand(), periods=int(request.periods))
        response.success = True
        response.message = f'stepped {request.periods} periods to t = {self.stamp_ns * 1e-9:.4f} s'
        return response


def main(args=None):
    run_node(SimRobotNode, args)


if __name__ == '__main__':
    main()

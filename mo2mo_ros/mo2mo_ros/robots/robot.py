"""The robot seam (ROS-free), as ros2_control's hardware interface has it: read() / write().

A `Robot` is one 3-axis brush robot as the control loop sees it, whatever is behind it (the MuJoCo
model, a real drive). Units and signs, per axis x, y, z of the robot's base frame (base_link; the
gantry does not rotate, so joint space is tool space):

    read()   -> RobotReading  stamp [ns] of the sample (the robot's clock: sim time in lockstep)
                               position [m]        brush tip, encoder reading
                               velocity [m/s]      d position / dt, backward difference over a period
                               external_force [N]  force the ENVIRONMENT exerts ON the robot (the
                                                   hand on the leader, the paper on the follower):
                                                   pressing down on paper reads +z
    write(command)            command [N]         actuator force ON the robot along each axis
                                                   (+z lifts); held for one control period

A loop owner calls read(), evaluates the law, then write() once per `period` [s]. A simulated robot
advances one period in write() (lockstep: nothing moves between read and write); a real robot moves
by itself and write() only hands the command to its drive, which must zero its force when no
command comes for its own timeout (the drive's watchdog). Bad input never reaches an actuator:
write() replaces a non-finite command by zero force and clamps it to the actuator limit, and says
which it did ('' / 'not finite' / 'clamped').

`MujocoRobot` is the simulated implementation (sim_robot's, and the composed loop's);
`HardwareRobotTemplate` is what a real one fills in (docs/driver_contract.md says what its ROS
driver must provide).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
import math
from typing import NamedTuple

import numpy as np

from mo2mo_ros.core.motion import CONTROL_PERIOD
from mo2mo_ros.robots.robot_model import BrushRobot, PaperContact, SensorConfig

#: what write() / set_hand() did to an input
CLEAN, NOT_FINITE, CLAMPED, BEYOND_RANGE = '', 'not finite', 'clamped', 'beyond range'


class RobotReading(NamedTuple):
    """One sample of a robot's sensors (see the module docstring for units and signs)."""
    stamp_ns: int
    position: np.ndarray        # (3,) [m]
    velocity: np.ndarray        # (3,) [m/s]
    external_force: np.ndarray  # (3,) [N]

    @property
    def finite(self) -> bool:
        # one sum is not finite when any term is (or, harmlessly, when it overflows)
        return math.isfinite(sum(self.position.tolist()) + sum(self.velocity.tolist())
                             + sum(self.external_force.tolist()))


class Robot(ABC):
    """One robot behind the seam: connect(), then read() / write() once per period, close().

    role: 'leader' or 'follower'; period [s]: the control period the robot runs at (the one
    parameter `control_period`, config/control_period.yaml). Implementations are not thread-safe: one loop
    owner calls them."""

    role: str
    period: float

    def connect(self) -> None:
        """Open the link to the robot (a drive: enable, a first read); the sim needs nothing."""

    def close(self) -> None:
        """Zero force, then release the link."""

    @abstractmethod
    def read(self) -> RobotReading:
        """The sensors' latest sample; the same sample again until the robot advances."""

    @abstractmethod
    def write(self, command) -> str:
        """Actuator force [N] (3,) for the next period; returns what was done to it ('' nothing,
        'not finite': zero force instead, 'clamped': to the actuator limit)."""


def finite_clamped(values, low, high) -> tuple[np.ndarray, str]:
    """values (3 forces) as a finite force within [low, high] per axis, and what was done.
    Python scalars: this runs for every input of every period."""
    x, y, z = values.tolist() if isinstance(values, np.ndarray) else values
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return np.zeros(3), NOT_FINITE
    (lx, ly, lz), (hx, hy, hz) = low, high
    if lx <= x <= hx and ly <= y <= hy and lz <= z <= hz:
        return np.array((x, y, z)), CLEAN
    return np.array((min(max(x, lx), hx), min(max(y, ly), hy), min(max(z, lz), hz))), CLAMPED


class MujocoRobot(Robot):
    """The MuJoCo brush robot (robot_model.BrushRobot) behind the seam, with its input checks
    and sensor model: what sim_robot drives over ROS and the composed loop calls directly.

    Its clock is the simulation's: stamp_ns advances by one period per advance(). write(command)
    is one lockstep period with the hand force last given to set_hand(). Counters (of every
    input since start): rejected_inputs (non-finite, zero force instead), out_of_range_inputs
    (hand forces beyond max_hand_force: a sensor fault, zero force instead), clamped_inputs
    (commands clamped to the actuator limit), non_finite_states (reads that were not finite)."""

    def __init__(self, role: str, period: float = CONTROL_PERIOD, home=None,
                 paper: PaperContact | None = None, sensors: SensorConfig | None = SensorConfig(),
                 max_hand_force: float = 50.0, model_path: str | None = None):
        if role not in ('leader', 'follower'):
            raise ValueError(f"role must be 'leader' or 'follower', not {role!r}")
        self.role = role
        self.sim = BrushRobot(with_paper=role == 'follower', paper=paper, home=home,
                              model_path=model_path, sensors=sensors)
        self.period = float(period)
        self.substeps = int(round(self.period / self.sim.timestep))
        if self.substeps < 1 or abs(self.substeps * self.sim.timestep - self.period) > 1e-9:
            raise ValueError(f'control_period = {period!r} s is refused: allowed a whole multiple '
                             f'of the physics timestep {self.sim.timestep:g} s')
        self.period_ns = int(round(self.period * 1e9))
        model = self.sim.model
        limited = model.actuator_ctrllimited.astype(bool)
        self.command_min = tuple(np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf).tolist())
        self.command_max = tuple(np.where(limited, model.actuator_ctrlrange[:, 1], np.inf).tolist())
        self.set_max_hand_force(max_hand_force)
        self.rejected_inputs = 0
        self.out_of_range_inputs = 0
        self.clamped_inputs = 0
        self.non_finite_states = 0
        self.stamp_ns = 0
        self.hand = np.zeros(3)

    # --- the MuJoCo model, for the node's standard interfaces and tests ----------------------
    @property
    def model(self):
        return self.sim.model

    @property
    def data(self):
        return self.sim.data

    @property
    def timestep(self) -> float:
        return self.sim.timestep

    @property
    def with_paper(self) -> bool:
        return self.sim.with_paper

    @property
    def position(self) -> np.ndarray:
        """Ground truth [m] (not the encoder's reading)."""
        return self.sim.position

    def applied_effort(self) -> list[float]:
        """[N] per joint: the actuator force the motors applied over the last period."""
        return self.sim.data.qfrc_actuator.tolist()

    def set_max_hand_force(self, value: float) -> None:
        self.max_hand_force = float(value)

    # --- inputs ------------------------------------------------------------------------------
    def sanitized_command(self, values) -> tuple[np.ndarray, str]:
        """A command as a finite force within the actuator limit, and what was done to it."""
        force, problem = finite_clamped(values, self.command_min, self.command_max)
        if problem == NOT_FINITE:
            self.rejected_inputs += 1
        elif problem == CLAMPED:
            self.clamped_inputs += 1
        return force, problem

    def sensed_hand(self, values) -> tuple[np.ndarray, str]:
        """The hand force read by its sensor, and what was done to it: '' nothing, else
        'not finite' or 'beyond range' (each a fault: zero force instead, never clamped)."""
        x, y, z = values.tolist() if isinstance(values, np.ndarray) else values
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            self.rejected_inputs += 1
            return np.zeros(3), NOT_FINITE
        limit = self.max_hand_force
        if abs(x) > limit or abs(y) > limit or abs(z) > limit:
            self.out_of_range_inputs += 1
            return np.zeros(3), BEYOND_RANGE
        return np.array((x, y, z)), CLEAN

    def set_hand(self, values) -> str:
        """The operator's hand force [N] (on the robot) for the next write(); a fault is zero."""
        self.hand, problem = self.sensed_hand(values)
        return problem

    # --- stepping ----------------------------------------------------------------------------
    def advance(self, actuator_force, hand_force=None, periods: int = 1) -> None:
        """Physics for `periods` control periods with these (already checked) inputs."""
        for _ in range(periods):
            self.sim.step(actuator_force, hand_force, self.substeps)
            self.stamp_ns += self.period_ns

    def write(self, command) -> str:
        force, problem = self.sanitized_command(command)
        self.advance(force, self.hand if self.role == 'leader' else None)
        return problem

    def read(self) -> RobotReading:
        """The sensors' reading of the current period: reading it again draws nothing."""
        s = self.sim
        reading = RobotReading(self.stamp_ns, s.measured_position, s.measured_velocity,
                               s.measured_external_force)
        if not reading.finite:
            self.non_finite_states += 1
        return reading

    def reset(self) -> None:
        """Back home at rest; time goes on (stamps stay monotonic)."""
        self.sim.reset()


class HardwareRobotTemplate(Robot):
    """Template of a real robot behind the seam: copy it, fill in the four methods.

    - connect(): open the drive (EtherCAT / CAN / serial), enable the amplifiers with zero force,
      read once so read() has a sample; raise with a one-line reason if the drive refuses.
    - read(): the latest encoder and force-sensor sample with its acquisition stamp (the drive's
      clock or time.monotonic_ns() at acquisition, never the time read() is called); convert to
      metres, m/s and newtons, signs as the module docstring says (the environment's force ON
      the robot). Do not block longer than a fraction of the period.
    - write(command): finite_clamped(command, low, high) with the drive's limits, then hand it
      to the drive; the drive itself must go to zero force when no command arrives for its
      timeout (docs/driver_contract.md: hold and watchdog).
    - close(): zero force, disable, release.
    The loop owner (control/loop.py, nodes/robot_loop.py) needs nothing else; over ROS the
    same robot is a driver node publishing what docs/driver_contract.md lists.
    """

    def __init__(self, role: str, period: float = CONTROL_PERIOD):
        self.role, self.period = role, float(period)

    def connect(self) -> None:
        raise NotImplementedError('open the drive here')

    def read(self) -> RobotReading:
        raise NotImplementedError('return the latest sensor sample here')

    def write(self, command) -> str:
        raise NotImplementedError('send the checked command to the drive here')

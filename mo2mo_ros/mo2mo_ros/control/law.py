"""Acceleration-based 4-channel bilateral control and motion copying (ROS-free).

Conventions: every vector is per axis (x, y, z); `force` of a robot is the external force the
environment exerts on it (the operator's hand on the leader, the paper on the follower), so
transparency means x_l - x_f -> 0 (differential mode) and f_l + f_f -> 0 (common mode).

    xdd_diff = -Kp (x_l - x_f) - Kd (v_l - v_f)                       position, paper Table I
    xdd_comm = +Kf (f_l + f_f) / Mn - Dc (v_l + v_f) / 2              force, with damping Dc
    leader   tau = Mn (xdd_comm + xdd_diff) / 2 + d_hat              (DOB compensation)
    follower tau = Mn (xdd_comm - xdd_diff) / 2 + d_hat

The common-mode force loop has no damping of its own: the force estimate reaches it through a
20 rad/s low-pass, and on stiff paper that lag turns the loop unstable once friction and the
hand's damping are gone. Dc injects the missing damping (and is felt by the operator as a light
viscous drag); controller tests check stiff paper, free air and a released leader.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from mo2mo_ros.core.motion import CONTROL_PERIOD
from mo2mo_ros.core.names import ROLES

GRAVITY = 9.81


def _vec(values) -> np.ndarray:
    if type(values) is np.ndarray and values.dtype == np.float64 and values.shape == (3,):
        return values.copy()  # the common case, per period: skip broadcast_to (~10x slower)
    return np.broadcast_to(np.asarray(values, dtype=float), (3,)).copy()


@dataclass
class ControllerConfig:
    period: float = CONTROL_PERIOD       # [s] control period (paper: 100 us)
    kp: float = 1200.0                   # [1/s^2] position P gain (paper Table I)
    kd: float = 70.0                     # [1/s] position D gain (paper Table I)
    kf: float = 1.0                      # [-] force gain, acceleration per N over Mn
    # [1/s] Dc per axis: most on z, where the stiff paper closes the force loop
    common_mode_damping: np.ndarray = field(default_factory=lambda: _vec([10.0, 10.0, 60.0]))
    pseudo_derivative_pole: float = 40.0  # [rad/s] g_pd: velocity from encoder (paper Table I)
    force_filter_pole: float = 20.0      # [rad/s] g_f: RFOB low-pass (paper Table I)
    dob_pole: float = 200.0              # [rad/s] DOB cut-off (paper gives none)
    # The observers need a velocity far faster than their own poles: the 40 rad/s pseudo-derivative
    # would make the DOB feed its own lag back (positive feedback above 40 rad/s).
    observer_velocity_pole: float = 1000.0  # [rad/s]
    nominal_mass: np.ndarray = field(default_factory=lambda: _vec([1.2, 0.7, 0.3]))  # [kg] Mn
    viscous_friction: np.ndarray = field(default_factory=lambda: _vec([3.0, 2.5, 2.0]))  # [N s/m]
    gravity_axis_mass: float = 0.3       # [kg] mass carried against gravity on z (RFOB removes it)
    max_force: float = 40.0              # [N] actuator command saturation per axis
    workspace_min: np.ndarray = field(default_factory=lambda: _vec([-0.01, -0.01, -0.015]))  # [m]
    workspace_max: np.ndarray = field(default_factory=lambda: _vec([0.21, 0.21, 0.07]))      # [m]

    def __post_init__(self):
        for name in ('nominal_mass', 'viscous_friction', 'common_mode_damping', 'workspace_min', 'workspace_max'):
            setattr(self, name, _vec(getattr(self, name)))

    @classmethod
    def from_dict(cls, values: dict) -> 'ControllerConfig':
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f'unknown controller settings: {sorted(unknown)}')
        return cls(**values)


def first_order_lowpass_step(previous, value, pole: float, period: float):
    """One backward-Euler step of pole / (s + pole)."""
    a = pole * period
    return (previous + a * value) / (1.0 + a)


class AxisObserver:
    """Encoder-side estimation for one robot: pseudo-derivative velocity, DOB and RFOB.

    DOB:  d_hat = g/(s+g) (tau + g Mn v) - g Mn v        (all disturbances, for compensation)
    RFOB: the same with the force low-pass pole, minus the known gravity and viscous friction:
          f_hat = -(d_hat_f - m g e_z - B v)              (external force on the robot)
    """

    def __init__(self, config: ControllerConfig):
        self.config = config
        self.reset()

    def reset(self, position=None) -> None:
        self.position = None if position is None else _vec(position)
        self.velocity = np.zeros(3)           # pseudo-derivative (g_pd): for the PD law
        self.observer_velocity = np.zeros(3)  # wide-band: for DOB / RFOB
        self._dob_state = np.zeros(3)
        self._rfob_state = np.zeros(3)
        self.disturbance = np.zeros(3)
        self.external_force = np.zeros(3)
        self._primed = False

    def _known_forces(self, velocity):
        c = self.config
        gravity = np.array([0.0, 0.0, c.gravity_axis_mass * GRAVITY])
        return gravity + c.viscous_friction * velocity

    def update(self, position, applied_force) -> None:
        """Advance one period given the new encoder position and the force applied since last."""
        c = self.config
        position = _vec(position)
        applied_force = _vec(applied_force)
        if self.position is None:
            self.position = position
        raw_velocity = (position - self.position) / c.period
        self.position = position
        self.velocity = first_order_lowpass_step(self.velocity, raw_velocity,
                                                 c.pseudo_derivative_pole, c.period)
        self.observer_velocity = first_order_lowpass_step(
            self.observer_velocity, raw_velocity, c.observer_velocity_pole, c.period)
        momentum_term = c.nominal_mass * self.observer_velocity
        if not self._primed:
            # Start the filters at steady state (robot at rest holding gravity): no start-up kick.
            self._dob_state = applied_force + c.dob_pole * momentum_term
            self._rfob_state = applied_force + c.force_filter_pole * momentum_term
            self._primed = True
        self._dob_state = first_order_lowpass_step(
            self._dob_state, applied_force + c.dob_pole * momentum_term, c.dob_pole, c.period)
        self.disturbance = self._dob_state - c.dob_pole * momentum_term
        self._rfob_state = first_order_lowpass_step(
            self._rfob_state, applied_force + c.force_filter_pole * momentum_term,
            c.force_filter_pole, c.period)
        rfob_disturbance = self._rfob_state - c.force_filter_pole * momentum_term
        self.external_force = -(rfob_disturbance - self._known_forces(self.observer_velocity))


@dataclass
class Saturation:
    """What a command clamp did this period, for logging limit hits."""
    force: bool = False
    workspace: bool = False
    envelope: bool = False     # a replay's envelope (motion_copy) limited the command


class BilateralController:
    """4-channel bilateral law; also the motion-copying law with a saved (virtual) leader.

    Per period, one step_*() call per robot answered: it updates the robot's observer with the
    new encoder position and the force applied since the last period (kept here, in `applied`),
    evaluates the law and returns the new actuator force. The low-level observe() / bilateral() /
    motion_copy() are what the steps are made of.
    """

    def __init__(self, config: ControllerConfig | None = None):
        self.config = config or ControllerConfig()
        self.leader = AxisObserver(self.config)
        self.follower = AxisObserver(self.config)
        self.last_saturation = Saturation()
        self.enabled = True        # False (e-stop): every step answers zero force
        self.gravity = np.array([0.0, 0.0, self.config.gravity_axis_mass * GRAVITY])
        self.applied = {role: self.gravity.copy() for role in ROLES}  # [N] since the last state
        self.sync_offset = np.zeros(3)   # [m] tolerated x_l - x_f, ramped to zero
        self._sync_periods = 0           # ramp length requested by start_sync()
        self._sync_remaining = 0

    def reset(self) -> None:
        self.leader.reset()
        self.follower.reset()

    def observer(self, role: str) -> AxisObserver:
        return self.leader if role == 'leader' else self.follower

    def start_sync(self, duration: float) -> None:
        """Pull the robots together over `duration` s from wherever the next bilateral step
        finds them, never in one jump."""
        self._sync_periods = max(int(round(duration / self.config.period)), 0)
        self._sync_remaining = -1   # measured at the next bilateral step

    def _apply(self, role: str, tau) -> np.ndarray:
        tau = tau if self.enabled else np.zeros(3)
        self.applied[role] = tau
        return tau

    def step_bilateral(self, leader_position, follower_position) -> tuple[np.ndarray, np.ndarray]:
        """One teleoperation period with both robots' encoder positions of the same instant."""
        self.leader.update(leader_position, self.applied['leader'])
        self.follower.update(follower_position, self.applied['follower'])
        if self._sync_remaining < 0:
            self.sync_offset = self.leader.position - self.follower.position
            self._sync_remaining = self._sync_periods
        if self._sync_remaining > 0:
            self._sync_remaining -= 1
            self.sync_offset *= self._sync_remaining / (self._sync_remaining + 1)
        else:
            self.sync_offset = np.zeros(3)
        tau_l, tau_f = self.bilateral(sync_offset=self.sync_offset)
        return self._apply('leader', tau_l), self._apply('follower', tau_f)

    def step_bilateral_one(self, role: str, position) -> np.ndarray:
        """Real-time bilateral: one robot's new sample against the other's latest."""
        self.observer(role).update(position, self.applied[role])
        if self.leader.position is None or self.follower.position is None:
            return self._apply(role, self.gravity.copy())
        tau_l, tau_f = self.bilateral()
        return self._apply(role, tau_l if role == 'leader' else tau_f)

    def step_motion_copy(self, follower_position, leader_position, leader_velocity,
                         leader_force, envelope=None) -> np.ndarray:
        """One replay period: the follower against a saved (virtual) leader sample; envelope
        (max_force, max_speed), e.g. a replay.TrajectoryLimits: see motion_copy()."""
        self.follower.update(follower_position, self.applied['follower'])
        return self._apply('follower', self.motion_copy(leader_position, leader_velocity,
                                                        leader_force, envelope))

    def step_released(self, role: str, position) -> np.ndarray:
        """Zero force (its partner is silent): the observer still follows the robot."""
        self.observer(role).update(position, self.applied[role])
        self.last_saturation = Saturation()
        return self._apply(role, np.zeros(3))

    def step_idle(self, role: str, position) -> np.ndarray:
        """Gravity compensation only: the robot floats."""
        self.observer(role).update(position, self.applied[role])
        self.last_saturation = Saturation()
        return self._apply(role, self.gravity.copy())

    def observe(self, leader_position=None, leader_applied=None,
                follower_position=None, follower_applied=None) -> None:
        if leader_position is not None:
            self.leader.update(leader_position, leader_applied)
        if follower_position is not None:
            self.follower.update(follower_position, follower_applied)

    def _references(self, x_l, v_l, f_l, x_f, v_f, f_f, sync_offset=0.0):
        c = self.config
        xdd_diff = -c.kp * (x_l - x_f - sync_offset) - c.kd * (v_l - v_f)
        xdd_comm = c.kf * (f_l + f_f) / c.nominal_mass - c.common_mode_damping * (v_l + v_f) / 2
        return xdd_diff, xdd_comm

    def _saturate(self, tau, position):
        c = self.config
        sat = Saturation()
        # Outside the workspace only forces pushing back inside are allowed.
        outside_low = position < c.workspace_min
        outside_high = position > c.workspace_max
        blocked = (outside_low & (tau < 0)) | (outside_high & (tau > 0))
        if blocked.any():
            sat.workspace = True
            tau = np.where(blocked, 0.0, tau)
        # np.clip's result, bit for bit (NaN and signed zeros included), at half its cost
        clipped = np.minimum(np.maximum(tau, -c.max_force), c.max_force)
        sat.force = bool((clipped != tau).any())
        return clipped, sat

    def bilateral(self, sync_offset=0.0) -> tuple[np.ndarray, np.ndarray]:
        """Actuator forces (leader, follower) for teleoperation; call after observe().

        sync_offset: a leader-follower position offset the differential mode tolerates, ramped
        to zero by the caller so robots that start apart are pulled together smoothly.
        """
        c, lead, f = self.config, self.leader, self.follower
        xdd_diff, xdd_comm = self._references(lead.position, lead.velocity, lead.external_force,
                                              f.position, f.velocity, f.external_force,
                                              sync_offset)
        tau_l = c.nominal_mass * (xdd_comm + xdd_diff) / 2 + lead.disturbance
        tau_f = c.nominal_mass * (xdd_comm - xdd_diff) / 2 + f.disturbance
        tau_l, sat_l = self._saturate(tau_l, lead.position)
        tau_f, sat_f = self._saturate(tau_f, f.position)
        self.last_saturation = Saturation(sat_l.force or sat_f.force,
                                          sat_l.workspace or sat_f.workspace)
        return tau_l, tau_f

    def motion_copy(self, leader_position, leader_velocity, leader_force,
                    envelope=None) -> np.ndarray:
        """Follower actuator force with a saved leader sample as the virtual leader.

        envelope (anything with max_force [N] and max_speed [m/s], e.g. a replay.TrajectoryLimits):
        per axis, the force beyond gravity compensation is clamped to +-max_force, and none that
        speeds the follower up is given while it moves faster than max_speed (it may brake). The
        workspace gate and actuator saturation still come last."""
        c, f = self.config, self.follower
        xdd_diff, xdd_comm = self._references(_vec(leader_position), _vec(leader_velocity),
                                              _vec(leader_force), f.position, f.velocity,
                                              f.external_force)
        tau_f = c.nominal_mass * (xdd_comm - xdd_diff) / 2 + f.disturbance
        limited = False
        if envelope is not None:
            tau_f, limited = self._envelope(tau_f, envelope.max_force, envelope.max_speed)
        tau_f, self.last_saturation = self._saturate(tau_f, f.position)
        self.last_saturation.envelope = limited
        return tau_f

    def _envelope(self, tau, max_force: float, max_speed: float) -> tuple[np.ndarray, bool]:
        """tau within the replay envelope (motion_copy()); tau itself when it already is."""
        net = tau - self.gravity
        velocity = self.follower.observer_velocity
        limited = np.minimum(np.maximum(net, -max_force), max_force)
        limited = np.where((np.abs(velocity) > max_speed) & (limited * velocity > 0), 0.0, limited)
        if np.array_equal(limited, net):
            return tau, False
        return self.gravity + limited, True

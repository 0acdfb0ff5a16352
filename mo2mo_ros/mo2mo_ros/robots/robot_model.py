"""MuJoCo model of the 3-DOF brush robot: the hardware stand-in behind the sim_robot node.

The robot is a Cartesian gantry, so joint space is tool space: q = (x, y, z) of the brush tip,
and each motor's force acts along one axis. The follower writes on a compliant paper (brush
bristles on paper on a desk) at z = 0; the leader has no paper and is pushed by the operator's
hand. `external_force` is what a force sensor between tool and environment reads (the ground
truth the controller's observers are validated against; the controller never uses it).
With a SensorConfig it also reports what hardware would, sampled once per step(): `measured_*`
from a quantised noisy linear encoder (velocity by backward difference) and a noisy force sensor.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

#: [m] brush tip at start and reset (the sims' home, the operator's rest), as config/ ships it
HOME = (0.145, 0.055, 0.02)
# The paper contact's impedance is held flat at this value (solimp d0 = dwidth), so the
# contact force is linear in penetration: F = k_acc * m_eff * r / (1 - d).
_CONTACT_IMPEDANCE = 0.9


def default_model_path() -> str:
    return str(resources.files('mo2mo_ros') / 'models' / 'brush_robot.xml')


@functools.lru_cache(maxsize=None)
def joint_ranges(model_path: str | None = None) -> tuple[tuple[float, float], ...]:
    """(low, high) [m] of each joint (x, y, z) as the MJCF limits it: where the tip can be."""
    model = mujoco.MjModel.from_xml_path(model_path or default_model_path())
    return tuple((float(low), float(high)) for low, high in model.jnt_range)


@dataclass
class PaperContact:
    stiffness: float = 1000.0   # [N/m] brush bristles + paper + desk, normal direction
    damping: float = 10.0       # [N s/m]
    friction: float = 0.3       # brush-on-paper sliding friction coefficient


@dataclass(frozen=True)
class SensorConfig:
    """Hardware-like sensors, per axis. Defaults: a 1 um optical linear scale whose interpolation
    jitter is ~0.2 count rms (so the count dithers near edges, as real readings do), and a small
    strain-gauge force sensor with 0.02 N rms white noise at 1 kHz, ~1 % of a 2-4 N writing force.
    """
    encoder_resolution: float = 1e-6   # [m] quantisation step; 0 = no quantisation
    encoder_noise: float = 0.2e-6      # [m] std of white noise added before quantisation
    force_noise: float = 0.02          # [N] std of white noise on each force component
    seed: int = 0                      # PCG64 seed of the noise

    def __post_init__(self):
        for name in ('encoder_resolution', 'encoder_noise', 'force_noise'):
            value = getattr(self, name)
            number = (isinstance(value, (int, float, np.integer, np.floating))
                      and not isinstance(value, bool))
            if not (number and math.isfinite(value) and value >= 0):
                raise ValueError(f'SensorConfig.{name} must be a finite number >= 0, not {value!r}')
        seed = self.seed
        if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
            raise ValueError(f'SensorConfig.seed must be an integer >= 0, not {seed!r}')


class BrushRobot:
    """One simulated robot. step() applies actuator (and hand) force for a number of physics steps.

    sensors=None: ideal sensors, the measured_* properties are the ground truth. With a SensorConfig
    each reset() and each step() with n_steps >= 1 samples one measurement (6 standard normals:
    3 encoder, then 3 force) that the measured_* properties repeat until the next sample.
    """

    def __init__(self, with_paper: bool, paper: PaperContact | None = None,
                 model_path: str | None = None, home: tuple[float, float, float] | None = None,
                 sensors: SensorConfig | None = None):
        self.model = mujoco.MjModel.from_xml_path(model_path or default_model_path())
        self.data = mujoco.MjData(self.model)
        self.with_paper = with_paper
        self.paper = paper or PaperContact()
        self._tool_body = self.model.body('z_carriage').id
        self._paper_geom = self.model.geom('paper').id
        self._tip_geom = self.model.geom('brush_tip').id
        self.moving_mass = self._axis_masses()
        self._configure_paper()
        self._home = np.array(home if home is not None else self.model.key('home').qpos, float)
        self._hand_force = np.zeros(3)
        self.sensors = sensors
        if sensors is not None:
            self._rng = np.random.Generator(np.random.PCG64(sensors.seed))
            self._normals = np.zeros(6)
            self._resolution = float(sensors.encoder_resolution)
            self._encoder_noise = float(sensors.encoder_noise)
            self._force_noise = float(sensors.force_noise)
            # Measurements as tuples of Python floats: scalar arithmetic on 3 values is ~3x
            # cheaper than numpy calls, and the same IEEE operations as the numpy formulas.
            self._measured_position = self._measured_velocity = self._force_sample = (0.0,) * 3
            self._measured_force: tuple[float, float, float] | None = None
        self.reset()

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def _axis_masses(self) -> np.ndarray:
        """Mass moved by each axis of the stack: x moves everything, z only the tool carriage."""
        mass = {name: self.model.body(name).mass[0] for name in ('x_carriage', 'y_carriage', 'z_carriage')}
        return np.array([mass['x_carriage'] + mass['y_carriage'] + mass['z_carriage'],
                         mass['y_carriage'] + mass['z_carriage'],
                         mass['z_carriage']])

    def _configure_paper(self) -> None:
        geom = self.model.geom(self._paper_geom)
        if not self.with_paper:
            geom.contype[:] = 0
            geom.conaffinity[:] = 0
            geom.rgba[:] = 0
            return
        # Negative solref = (-k, -b) in acceleration units per metre of penetration. MuJoCo scales
        # it by the contact's approximate effective mass, 1 / body_invweight0 of the tool body,
        # and by the flat impedance d / (1 - d); undo both to get N/m and N s/m.
        inverse_mass = self.model.body_invweight0[self._tool_body, 0]
        scale = (1.0 - _CONTACT_IMPEDANCE) * inverse_mass
        geom.solref[:] = (-self.paper.stiffness * scale, -self.paper.damping * scale)
        geom.solimp[:] = (_CONTACT_IMPEDANCE, _CONTACT_IMPEDANCE, 0.001, 0.5, 2.0)
        geom.friction[0] = self.paper.friction

    def reset(self, position=None) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self._home if position is None else np.asarray(position, float)
        self._hand_force[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        if self.sensors is not None:
            self._sample(0.0)

    def step(self, actuator_force, hand_force=None, n_steps: int = 1) -> None:
        self.data.ctrl[:] = actuator_force
        self._hand_force[:] = 0.0 if hand_force is None else hand_force
        self.data.xfrc_applied[self._tool_body, :3] = self._hand_force
        for _ in range(n_steps):
            mujoco.mj_step(self.model, self.data)
        if self.sensors is not None and n_steps >= 1:
            self._sample(n_steps * self.model.opt.timestep)

    def _sample(self, elapsed: float) -> None:
        """One measurement of the current state; elapsed [s] since the last one (0: none)."""
        self._rng.standard_normal(out=self._normals)
        n = self._normals.tolist()
        q = self.data.qpos.tolist()
        en, res = self._encoder_noise, self._resolution
        if res > 0.0:
            # round() is half-to-even like np.round; exact on floats of this size
            p = (round((q[0] + en * n[0]) / res) * res, round((q[1] + en * n[1]) / res) * res,
                 round((q[2] + en * n[2]) / res) * res)
        else:
            p = (q[0] + en * n[0], q[1] + en * n[1], q[2] + en * n[2])
        if elapsed > 0.0:
            prev = self._measured_position
            self._measured_velocity = ((p[0] - prev[0]) / elapsed, (p[1] - prev[1]) / elapsed,
                                       (p[2] - prev[2]) / elapsed)
        else:
            self._measured_velocity = (0.0, 0.0, 0.0)
        self._measured_position = p
        fn = self._force_noise
        self._force_sample = (fn * n[3], fn * n[4], fn * n[5])
        # The force's true part (contact_force, ~4 us) is evaluated at the first read: the state
        # only changes in step() and reset(), so it is the force at this sample, and a loop that
        # does not read it every period does not pay for it.
        self._measured_force = None

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def position(self) -> np.ndarray:
        return self.data.qpos.copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.data.qvel.copy()

    @property
    def applied_actuator_force(self) -> np.ndarray:
        """Actuator force after the motors' saturation."""
        return self.data.actuator_force.copy()

    def contact_force(self) -> np.ndarray:
        """Force of the paper on the brush tip, world frame [N]."""
        total = np.zeros(3)
        wrench = np.zeros(6)
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            if {contact.geom1, contact.geom2} != {self._paper_geom, self._tip_geom}:
                continue
            mujoco.mj_contactForce(self.model, self.data, i, wrench)
            # wrench is in the contact frame (rows of contact.frame), force from geom1 on geom2
            force = contact.frame.reshape(3, 3).T @ wrench[:3]
            total += force if contact.geom2 == self._tip_geom else -force
        return total

    @property
    def external_force(self) -> np.ndarray:
        """What a tool force sensor reads: paper contact plus the operator's hand [N]."""
        return self.contact_force() + self._hand_force

    @property
    def measured_position(self) -> np.ndarray:
        """Encoder reading [m], last sample: round((q + noise) / resolution) * resolution."""
        return self.position if self.sensors is None else np.array(self._measured_position)

    @property
    def measured_velocity(self) -> np.ndarray:
        """Last two encoder readings' backward difference over that step() [m/s]; 0 after reset."""
        return self.velocity if self.sensors is None else np.array(self._measured_velocity)

    @property
    def measured_external_force(self) -> np.ndarray:
        """Force sensor reading [N]: external_force plus white noise, from the last sample."""
        if self.sensors is None:
            return self.external_force
        if self._measured_force is None:
            f, noise = self.external_force.tolist(), self._force_sample
            self._measured_force = (f[0] + noise[0], f[1] + noise[1], f[2] + noise[2])
        return np.array(self._measured_force)

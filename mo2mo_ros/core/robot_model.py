"""MuJoCo model of the 3-DOF brush robot: the hardware stand-in behind the sim_robot node.

The robot is a Cartesian gantry, so joint space is tool space: q = (x, y, z) of the brush tip,
and each motor's force acts along one axis. The follower writes on a compliant paper (brush
bristles on paper on a desk) at z = 0; the leader has no paper and is pushed by the operator's
hand. `external_force` is what a force sensor between tool and environment reads (the ground
truth the controller's observers are validated against; the controller never uses it).
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

AXIS_NAMES = ('x', 'y', 'z')
# The paper contact's impedance is held flat at this value (solimp d0 = dwidth), so the
# contact force is linear in penetration: F = k_acc * m_eff * r / (1 - d).
_CONTACT_IMPEDANCE = 0.9


def default_model_path() -> str:
    return str(resources.files('mo2mo_ros') / 'models' / 'brush_robot.xml')


@dataclass
class PaperContact:
    stiffness: float = 1000.0   # [N/m] brush bristles + paper + desk, normal direction
    damping: float = 10.0       # [N s/m]
    friction: float = 0.3       # brush-on-paper sliding friction coefficient


class BrushRobot:
    """One simulated robot. step() applies actuator (and hand) force for a number of physics steps."""

    def __init__(self, with_paper: bool, paper: PaperContact | None = None,
                 model_path: str | None = None, home: tuple[float, float, float] | None = None):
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

    def step(self, actuator_force, hand_force=None, n_steps: int = 1) -> None:
        self.data.ctrl[:] = actuator_force
        self._hand_force[:] = 0.0 if hand_force is None else hand_force
        self.data.xfrc_applied[self._tool_body, :3] = self._hand_force
        for _ in range(n_steps):
            mujoco.mj_step(self.model, self.data)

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

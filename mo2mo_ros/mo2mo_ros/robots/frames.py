"""The robot's frames as TF carries them (ROS-free): the URDF's links and the transforms between.

Made from the compiled MuJoCo model with the link names of robots/urdf.py, so the frames are the
URDF's (robot_state_publisher would send the same): a body without a joint and every site are a
fixed transform (tf_static), a body with one slide or hinge joint a moving one (tf), its
translation and rotation at joint value q those of the URDF joint (origin, then q along or about
the axis). Rotations are TF's quaternions (x, y, z, w).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mo2mo_ros.robots.urdf import link_names


@dataclass(frozen=True)
class Frame:
    """One link's transform from its parent: fixed (joint None) or moved by a joint."""
    parent: str
    child: str
    translation: tuple[float, float, float]       # of the joint's origin [m]
    rotation: tuple[float, float, float, float]   # of the joint's origin (x, y, z, w)
    joint: int | None = None                      # index in the state's position (model joint)
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    revolute: bool = False

    def at(self, q: float) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """(translation, rotation) of this link from its parent at joint value q."""
        if self.joint is None:
            return self.translation, self.rotation
        x, y, z, w = self.rotation
        if not self.revolute:
            # the slide is along the axis in the child's frame, which the origin rotated
            offset = np.zeros(3)
            mujoco.mju_rotVecQuat(offset, np.asarray(self.axis) * q, np.array([w, x, y, z]))
            return tuple((np.asarray(self.translation) + offset).tolist()), self.rotation
        turn, out = np.zeros(4), np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, np.asarray(self.axis, float), q)
        mujoco.mju_mulQuat(out, np.array([w, x, y, z]), turn)
        return self.translation, (float(out[1]), float(out[2]), float(out[3]), float(out[0]))


def _xyzw(quat) -> tuple[float, float, float, float]:
    w, x, y, z = (float(v) + 0.0 for v in quat)
    return (x, y, z, w)


def robot_frames(model: mujoco.MjModel) -> tuple[list[Frame], list[Frame]]:
    """(fixed, moving) frames of the model's links, parents before children."""
    names = link_names(model)
    fixed, moving = [], []
    for b in range(1, model.nbody):
        parent, child = names[model.body_parentid[b]], names[b]
        translation = tuple(float(v) + 0.0 for v in model.body_pos[b])
        rotation = _xyzw(model.body_quat[b])
        count = int(model.body_jntnum[b])
        if count == 0:
            fixed.append(Frame(parent, child, translation, rotation))
            continue
        j = int(model.body_jntadr[b])
        kind = int(model.jnt_type[j])
        if count > 1 or kind not in (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE)):
            raise ValueError(f'body {child!r}: TF needs one slide or hinge joint per link')
        moving.append(Frame(parent, child, translation, rotation, joint=j,
                            axis=tuple(float(v) for v in model.jnt_axis[j]),
                            revolute=kind == int(mujoco.mjtJoint.mjJNT_HINGE)))
    for s in range(model.nsite):
        fixed.append(Frame(names[model.site_bodyid[s]], model.site(s).name,
                           tuple(float(v) + 0.0 for v in model.site_pos[s]), _xyzw(model.site_quat[s])))
    return fixed, moving

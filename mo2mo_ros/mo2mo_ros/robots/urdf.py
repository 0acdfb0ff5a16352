"""URDF of the brush robot, generated from its MJCF (ROS-free), so the two never disagree.

    generate_urdf [--model brush_robot.xml] [--output urdf/brush_robot.urdf]   (tools/generate_urdf.py)

The compiled MuJoCo model is the source: every body below the world is a link, its joint (one
slide or hinge joint, or none) the URDF joint from its parent (origin = the body's offset,
axis and limits from the MJCF, effort from the joint's actuator, damping and friction from
the joint's damping and frictionloss), its mass and inertia the link's inertial; every site is a
fixed frame (a link of the site's name: `tip`, the brush tip, is the tool frame). The world body
is `base_link`. Boxes, cylinders and spheres are the links' visuals; planes (the paper, which
only the follower has) are left out. URDF wants a velocity limit that the MJCF does not model:
the replay speed limit's default (replay.TrajectoryLimits.max_speed) is written.

urdf/brush_robot.urdf is this module's output, checked in and installed to share/mo2mo_ros/urdf/
(test/test_standard_interfaces.py regenerates it and compares).
"""
from __future__ import annotations

import math
from pathlib import Path
import re
from xml.sax.saxutils import quoteattr, unescape

import mujoco
import numpy as np

from mo2mo_ros.core.replay import TrajectoryLimits
from mo2mo_ros.robots.robot_model import default_model_path

#: name of the MJCF world body in the URDF (robot_state_publisher's root)
BASE_LINK = 'base_link'
#: the MJCF site (and URDF link) of the brush tip: the tool frame, where the force is measured
TOOL_FRAME = 'tip'
#: [m/s] velocity limit of every joint: not in the MJCF (URDF requires one)
VELOCITY_LIMIT = TrajectoryLimits.max_speed
_JOINT_TYPES = {int(mujoco.mjtJoint.mjJNT_SLIDE): 'prismatic', int(mujoco.mjtJoint.mjJNT_HINGE): 'revolute'}


def _num(value: float) -> str:
    return repr(float(value) + 0.0)  # shortest round trip; no '-0.0'


def _vec(values) -> str:
    return ' '.join(_num(v) for v in values)


def _vec32(values) -> str:
    """float32 values (MuJoCo's colours) as written in the MJCF: 0.6, not 0.6000000238418579."""
    return ' '.join(str(np.float32(v) + np.float32(0.0)) for v in values)


def quat_to_rpy(quat) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a MuJoCo quaternion (w, x, y, z)."""
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(quat, float))
    r = m.reshape(3, 3)
    return (math.atan2(r[2, 1], r[2, 2]), math.asin(max(-1.0, min(1.0, -r[2, 0]))),
            math.atan2(r[1, 0], r[0, 0]))


def _origin(pos, quat) -> str:
    rpy = quat_to_rpy(quat)
    return (f'<origin xyz="{_vec(pos)}"' + (f' rpy="{_vec(rpy)}"' if any(rpy) else '') + '/>')


def _visual(model: mujoco.MjModel, g: int) -> list[str]:
    kind, size = model.geom_type[g], model.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        shape = f'<box size="{_vec(2 * size)}"/>'
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        shape = f'<cylinder radius="{_num(size[0])}" length="{_num(2 * size[1])}"/>'
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        shape = f'<sphere radius="{_num(size[0])}"/>'
    elif kind == mujoco.mjtGeom.mjGEOM_PLANE:
        return []
    else:
        raise ValueError(f'geom {model.geom(g).name!r}: type {mujoco.mjtGeom(kind).name} has no URDF '
                         'visual here')
    name = model.geom(g).name
    return ['    <visual>', f'      {_origin(model.geom_pos[g], model.geom_quat[g])}',
            f'      <geometry>{shape}</geometry>',
            f'      <material name={quoteattr(name)}><color rgba="{_vec32(model.geom_rgba[g])}"/>'
            '</material>', '    </visual>']


def _link(model: mujoco.MjModel, b: int, name: str) -> list[str]:
    lines = [f'  <link name={quoteattr(name)}>']
    if b > 0 and model.body_mass[b] > 0:
        i = model.body_inertia[b]   # principal moments, in the frame body_iquat
        lines += ['    <inertial>', f'      {_origin(model.body_ipos[b], model.body_iquat[b])}',
                  f'      <mass value="{_num(model.body_mass[b])}"/>',
                  f'      <inertia ixx="{_num(i[0])}" ixy="0.0" ixz="0.0" iyy="{_num(i[1])}" '
                  f'iyz="0.0" izz="{_num(i[2])}"/>', '    </inertial>']
    for g in np.flatnonzero(model.geom_bodyid == b):
        lines += _visual(model, int(g))
    return [lines[0][:-1] + '/>'] if len(lines) == 1 else lines + ['  </link>']


def _effort(model: mujoco.MjModel, j: int) -> float:
    """Largest force (torque) the joint's actuators can apply; inf when unlimited."""
    total = 0.0
    for a in np.flatnonzero((model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT)
                            & (model.actuator_trnid[:, 0] == j)):
        limits = [math.inf]
        if model.actuator_forcelimited[a]:
            limits.append(np.abs(model.actuator_forcerange[a]).max())
        if model.actuator_ctrllimited[a]:
            limits.append(np.abs(model.actuator_ctrlrange[a] * model.actuator_gear[a, 0]).max())
        total += min(limits)
    return total


def _joint(model: mujoco.MjModel, b: int, parent: str, child: str) -> list[str]:
    count = model.body_jntnum[b]
    origin = f'    {_origin(model.body_pos[b], model.body_quat[b])}'
    if count == 0:
        return [f'  <joint name={quoteattr(child + "_fixed")} type="fixed">', origin,
                f'    <parent link={quoteattr(parent)}/>', f'    <child link={quoteattr(child)}/>',
                '  </joint>']
    j = int(model.body_jntadr[b])
    kind = _JOINT_TYPES.get(int(model.jnt_type[j]))
    if count > 1 or kind is None:
        raise ValueError(f'body {child!r}: URDF needs one slide or hinge joint per link, not '
                         f'{count} ({mujoco.mjtJoint(model.jnt_type[j]).name})')
    if not np.allclose(model.jnt_pos[j], 0.0):
        raise ValueError(f'joint {model.joint(j).name!r}: an offset joint anchor is not supported')
    limited = bool(model.jnt_limited[j])
    if kind == 'revolute' and not limited:
        kind = 'continuous'
    lines = [f'  <joint name={quoteattr(model.joint(j).name)} type="{kind}">', origin,
             f'    <parent link={quoteattr(parent)}/>', f'    <child link={quoteattr(child)}/>',
             f'    <axis xyz="{_vec(model.jnt_axis[j])}"/>']
    effort = _effort(model, j)
    if limited or math.isfinite(effort):
        low, high = model.jnt_range[j] if limited else (-math.inf, math.inf)
        bounds = f'lower="{_num(low)}" upper="{_num(high)}" ' if limited else ''
        lines.append(f'    <limit {bounds}effort="{_num(effort)}" velocity="{_num(VELOCITY_LIMIT)}"/>')
    dof = model.jnt_dofadr[j]
    lines.append(f'    <dynamics damping="{_num(model.dof_damping[dof])}" '
                 f'friction="{_num(model.dof_frictionloss[dof])}"/>')
    return lines + ['  </joint>']


def prefixed(urdf: str, prefix: str) -> str:
    """The URDF with every link name (and the joints' parent and child links) prefixed, as TF's
    frames are by robot_state_publisher's frame_prefix; joint names stay (JointState's)."""
    if not prefix:
        return urdf
    return re.sub(r'(<link name=|<parent link=|<child link=)"([^"]*)"',
                  lambda m: f'{m.group(1)}{quoteattr(prefix + unescape(m.group(2)))}', urdf)


def link_names(model: mujoco.MjModel) -> list[str]:
    """The URDF link name of each MJCF body (the world body is BASE_LINK); sites keep theirs."""
    return [BASE_LINK] + [model.body(b).name or f'body{b}' for b in range(1, model.nbody)]


def generate_urdf(model_path: str | None = None) -> str:
    """The URDF text of an MJCF model (default: the brush robot)."""
    path = model_path or default_model_path()
    model = mujoco.MjModel.from_xml_path(str(path))
    names = link_names(model)
    lines = ['<?xml version="1.0"?>',
             f'<!-- Generated from {Path(path).name} by `generate_urdf` (mo2mo_ros.robots.urdf): '
             'do not edit; regenerate. -->',
             f'<robot name={quoteattr(model.names[:model.names.index(0)].decode() or "robot")}>']
    for b in range(model.nbody):
        lines += _link(model, b, names[b])
        if b > 0:
            lines += _joint(model, b, names[model.body_parentid[b]], names[b])
    for s in range(model.nsite):
        name = model.site(s).name
        lines += [f'  <link name={quoteattr(name)}/>',
                  f'  <joint name={quoteattr(name + "_fixed")} type="fixed">',
                  f'    {_origin(model.site_pos[s], model.site_quat[s])}',
                  f'    <parent link={quoteattr(names[model.site_bodyid[s]])}/>',
                  f'    <child link={quoteattr(name)}/>', '  </joint>']
    return '\n'.join(lines + ['</robot>', ''])

"""The names every part shares, spelled once: robots, their topics, the axes, the skills.

ROS-free (plain strings): nodes, tools, the client, the CLI and the core all take them from here.
None of these may change without changing what is on disk (bag topics and labels, config keys)
and on the wire (topic names).
"""
from __future__ import annotations

# --- robots ----------------------------------------------------------------------------------
LEADER, FOLLOWER = 'leader', 'follower'
ROLES = (LEADER, FOLLOWER)
#: the saved motion a replay drives the follower with, recorded and shown as a robot of its own
VIRTUAL_LEADER = 'virtual_leader'
#: header.frame_id of the robot loop's RobotState messages: the robot's role, as sim_robot
#: (/<role>/state) and bilateral_controller (/motion/<role>) stamp them
ROBOT_FRAMES = (*ROLES, VIRTUAL_LEADER)


# --- topics ----------------------------------------------------------------------------------
# The topics of one robot pair, relative to its nodes' namespace: /leader/state, /motion/leader...
# in the root namespace, /pair2/leader/state, /pair2/motion/leader... for nodes started in /pair2
# (motion_copy_system --namespace /pair2, or -r __ns:=/pair2 of each executable; the sims in
# /pair2/leader and /pair2/follower). /clock, /rosout and /diagnostics stay global.
#: The leaves of a robot's own topics (sim_robot's, in the namespace of its role)
STATE, COMMAND, HAND_WRENCH = 'state', 'command', 'hand_wrench'
JOINT_STATES, EXTERNAL_WRENCH, ROBOT_DESCRIPTION = 'joint_states', 'external_wrench', 'robot_description'


def robot_topic(role: str, name: str) -> str:
    """A robot's own topic (state, command, hand_wrench): `name` of sim_robot in namespace role."""
    return f'{role}/{name}'


def motion_topic(name: str) -> str:
    """What the controller saves: leader, follower, virtual_leader."""
    return f'motion/{name}'


#: The leader's saved motion as a bag of the root namespace holds it: what is trained on,
#: translated and replayed (the translator's `topic`, the controller's `trajectory_topic`)
LEADER_MOTION = '/' + motion_topic(LEADER)
#: The follower's saved motion: what a replay bag shows the robot doing
FOLLOWER_MOTION = '/' + motion_topic(FOLLOWER)
#: The replayed trajectory, as the controller publishes it during a replay
VIRTUAL_LEADER_MOTION = '/' + motion_topic(VIRTUAL_LEADER)
#: The follower's measured state (sim_robot in /follower)
FOLLOWER_STATE = '/' + robot_topic(FOLLOWER, STATE)


# --- axes ------------------------------------------------------------------------------------
#: position axes [m], in the order of every (N, 3) position array and 3-element parameter
POSITION_AXES = ('x', 'y', 'z')
#: force axes [N] (the external force), in the order of every (N, 3) force array
FORCE_AXES = ('fx', 'fy', 'fz')
#: Channel names of Motion.channels(), in order: position x, y, z then force x, y, z
AXES = POSITION_AXES + FORCE_AXES
#: how tables and figures print each axis (the paper's Table II: x, y, z, Fx, Fy, Fz)
AXIS_LABELS = {'x': 'x', 'y': 'y', 'z': 'z', 'fx': 'Fx', 'fy': 'Fy', 'fz': 'Fz'}
#: the SI unit of each axis
AXIS_UNITS = {**dict.fromkeys(POSITION_AXES, 'm'), **dict.fromkeys(FORCE_AXES, 'N')}
#: the unit figures show each axis in, and its factor from the SI unit (a stroke is millimetres)
FIGURE_UNITS = {**dict.fromkeys(POSITION_AXES, ('mm', 1e3)), **dict.fromkeys(FORCE_AXES, ('N', 1.0))}


def axis_label(axis: str, unit: str | None = None) -> str:
    """'x [mm]', 'Fz [N]': an axis as figures label it (unit: its FIGURE_UNITS one by default)."""
    return f'{AXIS_LABELS[axis]} [{FIGURE_UNITS[axis][0] if unit is None else unit}]'


# --- skills ----------------------------------------------------------------------------------
#: The bag label `skill` of a demonstration, and the Write action's skill
EXPERT, NON_EXPERT = 'expert', 'non-expert'
SKILLS = (EXPERT, NON_EXPERT)
#: The ceiling reference's writer: the expert with every random skill term off
#: (operator.profiles.ideal_profile), a profile the operator writes but no demonstration's skill
IDEAL_WRITER = 'ideal-expert'
#: Every profile the operator's Write action takes
WRITERS = SKILLS + (IDEAL_WRITER,)
#: The bag label `skill` of a translation, and its row in Table II, the card and the summaries
GENERATED = 'generated'


def profile_key(skill: str) -> str:
    """A skill's key in the config files (operator profiles, seed lists): 'non_expert' for the
    label 'non-expert'; a key given is returned as it is."""
    return skill.replace('-', '_')


def skill_of_label(label) -> str | None:
    """EXPERT / NON_EXPERT from a bag's skill label, tolerant of spelling ('non_expert',
    'Non expert', 'novice', 'beginner'); None for any other label."""
    skill = str(label or '').strip().lower().replace('_', '-').replace(' ', '-')
    if skill in (NON_EXPERT, 'nonexpert', 'novice', 'beginner'):
        return NON_EXPERT
    return EXPERT if skill == EXPERT else None

"""The motion-copying graph described once: each node's executable, parameters file and
namespace. client/graph.py brings it up (`mo2mo up`, the demo, transfer); robot_loop and
motion_copy_system compose its robot loop from it. ROS-free: what the graph is, not how it runs."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NodeSpec:
    name: str            # as `mo2mo up --nodes` names it
    executable: str      # of package mo2mo_ros
    params_file: str     # in the config folder
    namespace: str = '/'           # within the graph's namespace
    robot_loop: bool = False       # one of the nodes robot_loop / motion_copy_system compose
    output: str = ''               # its output_dir: this folder under the graph's output folder
    default: bool = True           # started when no --nodes is given

    def remapped_namespace(self, namespace: str) -> str:
        """Its namespace in the graph's: /pair2 + /leader -> /pair2/leader."""
        graph = '/' + namespace.strip('/')
        return graph if self.namespace == '/' else graph.rstrip('/') + self.namespace


#: The nodes of the graph, in start order; motion_copy_system (or robot_loop) composes the
#: robot_loop ones.
GRAPH = (
    NodeSpec('leader', 'sim_robot', 'sim_leader.yaml', '/leader', robot_loop=True),
    NodeSpec('follower', 'sim_robot', 'sim_follower.yaml', '/follower', robot_loop=True),
    NodeSpec('controller', 'bilateral_controller', 'bilateral_controller.yaml', robot_loop=True),
    NodeSpec('operator', 'operator', 'operator.yaml', robot_loop=True),
    NodeSpec('recorder', 'recorder', 'recorder.yaml', output='bags'),
    NodeSpec('translator', 'translator', 'translator.yaml', output='translations'),
    NodeSpec('live_view', 'live_view', 'live_view.yaml', default=False),
)
NODE_NAMES = tuple(spec.name for spec in GRAPH)


def select_nodes(names=None, live_view: bool = False) -> tuple[NodeSpec, ...]:
    """The specs named (any order; GRAPH's order kept), else the default ones (+ live_view)."""
    if names:
        unknown = sorted(set(names) - set(NODE_NAMES))
        if unknown:
            raise ValueError(f'unknown node(s) {", ".join(unknown)}: choose from '
                             f'{", ".join(NODE_NAMES)}')
        return tuple(spec for spec in GRAPH if spec.name in names)
    return tuple(spec for spec in GRAPH if spec.default or (live_view and spec.name == 'live_view'))

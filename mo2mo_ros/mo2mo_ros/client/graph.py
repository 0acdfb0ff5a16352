"""The motion-copying graph brought up as node processes, from its description (nodes/layout.py).

`mo2mo up`, the demo and transfer start the graph from GRAPH: the robot loop (the two sims,
bilateral_controller, operator), composed in one robot_loop process or one process each,
and the recorder, translator and (on request) live_view, each with its parameters file from the
config folder, started as `ros2 run` starts them (tools/processes.NodeProcess). Each node process
lives no longer than the process that made the Graph (it watches its parent: a pipe), and refuses
to start where a node of its name already runs on the domain (nodes/common.check_graph_free).
"""
from __future__ import annotations

from pathlib import Path
import time

from mo2mo_ros.core.paths import config_dir
from mo2mo_ros.nodes.common import PERIOD_FILE
from mo2mo_ros.nodes.layout import GRAPH, NODE_NAMES, NodeSpec, select_nodes  # noqa: F401
from mo2mo_ros.tools.processes import NodeProcess

CONFIG_DIR = config_dir()   # the source tree's, else the installed share/mo2mo_ros/config


def log(message: str) -> None:
    print(f'[mo2mo {time.strftime("%H:%M:%S")}] {message}', flush=True)


class Graph:
    """The node processes of the motion-copying system, stopped with SIGINT on exit.

    out: logs go to out/logs, bags to out/bags, translations to out/translations;
    separate: one process per robot-loop node instead of one composed process;
    nodes: the specs to start (select_nodes()); namespace: the graph's (every node's under it);
    overrides: {node name: {parameter: value}} on top of its parameters file."""

    #: the executable that composes the robot loop's nodes: robot_loop (one thread owning the
    #: period, no DDS inside the loop) or motion_copy_system (the same nodes over DDS in one
    #: process); robot_loop records the protocol's trials 1.5x faster (docs/robot_loop.md)
    composed_executable = 'robot_loop'

    def __init__(self, out: Path, config_dir: Path = CONFIG_DIR, separate: bool = False,
                 live_view: bool = False, nodes=None, namespace: str = '/',
                 overrides: dict | None = None, say=log):
        self.out, self.config, self.separate = Path(out), Path(config_dir), separate
        self.nodes = tuple(nodes) if nodes is not None else select_nodes(live_view=live_view)
        self.namespace = '/' + namespace.strip('/')
        self.overrides = overrides or {}
        self.say = say
        self.processes: list[NodeProcess] = []

    def _start(self, spec: NodeSpec) -> None:
        period = (['--params-file', str(self.config / PERIOD_FILE)]   # the loop's one period
                  if spec.executable in ('sim_robot', 'bilateral_controller') else [])
        args = [*period, '--params-file', str(self.config / spec.params_file)]
        node_ns = spec.remapped_namespace(self.namespace)
        if node_ns != '/':
            args += ['-r', f'__ns:={node_ns}']
        params = dict(self.overrides.get(spec.name, {}))
        if spec.output:
            params.setdefault('output_dir', str(self.out / spec.output))
        for name, value in params.items():
            args += ['-p', f'{name}:={value}']
        log_name = spec.params_file.replace('.yaml', '')
        self.processes.append(NodeProcess(spec.executable, args,
                                          self.out / 'logs' / f'{log_name}.log'))

    def __enter__(self) -> 'Graph':
        try:
            loop = [spec for spec in self.nodes if spec.robot_loop]
            composed = (not self.separate and len(loop) == sum(s.robot_loop for s in GRAPH))
            if composed:
                args = ['--config-dir', str(self.config)]
                if self.namespace != '/':
                    args += ['--namespace', self.namespace]
                self.processes.append(NodeProcess(
                    self.composed_executable, [],
                    self.out / 'logs' / f'{self.composed_executable}.log', args=args))
            for spec in self.nodes:
                if not (composed and spec.robot_loop):
                    self._start(spec)
        except BaseException:
            self.__exit__()
            raise
        self.say(f'graph up: {len(self.processes)} node processes, logs in {self.out / "logs"}')
        return self

    def check_alive(self) -> None:
        for p in self.processes:
            if not p.alive():
                raise RuntimeError(f'node {p.name} exited ({p.process.returncode}); its log:\n'
                                   + p.log_tail())

    def __exit__(self, *exc) -> None:
        codes = {p.log_path.stem: p.stop() for p in reversed(self.processes)}
        bad = {name: code for name, code in codes.items() if code != 0}
        self.say('graph stopped' + (f'; non-zero exits: {bad}' if bad else ' cleanly'))

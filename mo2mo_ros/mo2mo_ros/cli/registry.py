"""The verbs of `mo2mo`: what one is, and finding them (every module of mo2mo_ros.cli.verbs)."""
from __future__ import annotations

from dataclasses import dataclass, field
import importlib
import pkgutil
from typing import Callable


class CliError(Exception):
    """What the user can fix, said in one line (main prints it, exit 1)."""


@dataclass(frozen=True)
class Verb:
    name: str                     # mo2mo NAME
    summary: str                  # one line, in mo2mo --help
    example: str                  # a command line that works, in --help
    run: Callable                 # run(args: argparse.Namespace) -> exit status (None: 0)
    add_arguments: Callable = field(default=lambda parser: None)
    rank: int = 50                # order in --help (lower first), then by name
    offline: bool = False         # needs no graph: no --ns / --timeout
    passthrough: bool = False     # run(argv: list[str]): a tool with its own command line


def discover() -> list[Verb]:
    """Every VERB / VERBS of the modules in mo2mo_ros.cli.verbs, by rank then name."""
    from mo2mo_ros.cli import verbs as package
    found = []
    for module_info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f'{package.__name__}.{module_info.name}')
        found += list(getattr(module, 'VERBS', ())) + (
            [module.VERB] if hasattr(module, 'VERB') else [])
    names = [v.name for v in found]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise RuntimeError(f'verbs defined twice: {duplicates}')
    return sorted(found, key=lambda v: (v.rank, v.name))


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(the verb's own arguments, ['--ros-args', ... '--'?] blocks for rclpy), as a node's
    command line is split (tools/train.strip_ros_args drops the same blocks)."""
    own, ros, inside = [], [], False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
            ros.append(arg)
        elif inside:
            ros.append(arg)
        else:
            own.append(arg)
    return own, ros

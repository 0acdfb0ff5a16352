"""The package's import graph by room (issue 32, README.md's Layout): no import circle between
rooms and no arrow from a domain room or core/ up to the adapters (nodes/, cli/, tools/, client/,
testing/). Pure Python: the modules' own source read with ast, every import counted (a late
import inside a function is still an arrow), nothing imported.

A room is a sibling package of mo2mo_ros/mo2mo_ros (bags, characters, ...). core/ is the ground
room of GROUND's modules; a core module not (yet) in GROUND counts as a room of its own
('core.replay'), so what still waits in core/ for its room cannot hide a circle. A shim left at
an old path (a module whose docstring starts with 'Moved to mo2mo_ros.') is no arrow: it only
keeps old importers working until they move.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'mo2mo_ros'
ADAPTERS = {'nodes', 'cli', 'tools', 'client', 'testing'}
#: The ground room: base types and helpers every room may use (core/).
GROUND = {'__init__', 'motion', 'names', 'paths', 'progress', 'runs'}
SHIM_MARK = 'Moved to mo2mo_ros.'
#: Where each room's seam is defined (top-level class or constant): one home each, in its room.
HOMES = {
    'BilateralController': 'control/law.py', 'ControllerConfig': 'control/law.py',
    'ControlLoop': 'control/loop.py', 'EStopLatch': 'control/loop.py', 'Outputs': 'control/loop.py',
    # the loop's period, needed by robots/ and control/ alike (control/ stands on robots/)
    'CONTROL_PERIOD': 'core/motion.py',
    # translators/: the seam, and the GAN (pix2pix's define_G in networks.py, the model apart)
    'MotionTranslator': 'translators/base.py', 'TranslatorKind': 'translators/base.py',
    'define_G': 'translators/gan/networks.py', 'Pix2Pix1d': 'translators/gan/model.py',
}
#: core/ modules and packages that moved to their room (issue 32): nothing, no shim, left at the old path.
MOVED_OUT_OF_CORE = {'control.py': 'control/law.py', 'control_loop.py': 'control/loop.py',
                     'gan': 'translators/gan'}
#: Rooms opened without torch (`mo2mo --help`, the node and `train` of an expert hand stay light):
#: their eager imports, followed through the package, never reach torch; a GAN loads it late.
LIGHT_ROOMS = ('mo2mo_ros.translators',)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def room_of(module: str) -> str | None:
    """The room of a module 'mo2mo_ros.a.b...' ('a', or 'core.b' for core outside GROUND);
    None for the package itself."""
    parts = module.split('.')[1:]
    if not parts:
        return None
    if parts[0] == 'core' and len(parts) > 1 and parts[1] not in GROUND:
        return f'core.{parts[1]}'
    return parts[0]


def is_shim(tree: ast.Module) -> bool:
    doc = ast.get_docstring(tree) or ''
    return doc.startswith(SHIM_MARK)


def import_target(path: Path, node: ast.ImportFrom) -> str:
    """The absolute module a `from ... import` in the file at path names (relative ones
    resolved against the file's package)."""
    if not node.level:
        return node.module or ''
    here = module_name(path).split('.')
    package = here if path.name == '__init__.py' else here[:-1]
    base = package[:len(package) - node.level + 1]
    return '.'.join(base + ([node.module] if node.module else []))


def imports_of(path: Path, tree: ast.Module) -> set[str]:
    """Every mo2mo_ros module (or name in one) the file imports, absolute."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split('.')[0] == 'mo2mo_ros')
        elif isinstance(node, ast.ImportFrom):
            target = import_target(path, node)
            if target.split('.')[0] != 'mo2mo_ros':
                continue
            # `from mo2mo_ros import bags` / `from ..core import motion`: the names may be modules
            found.update(f'{target}.{a.name}' for a in node.names)
    return found


def room_graph() -> tuple[dict, dict, list]:
    """({room: {room it imports}}, {(from, to): [example 'module -> import']}, [shim modules])."""
    graph, why, shims = {}, {}, []
    for path in sorted(PACKAGE.rglob('*.py')):
        tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
        name = module_name(path)
        if is_shim(tree):
            shims.append(name)
            continue
        source = room_of(name)
        if source is None:
            continue
        graph.setdefault(source, set())
        for target in imports_of(path, tree):
            room = room_of(target)
            if room is None or room == source:
                continue
            graph[source].add(room)
            why.setdefault((source, room), []).append(f'{name} -> {target}')
    return graph, why, shims


def cycles(graph: dict) -> list[list[str]]:
    """The strongly connected components of more than one room (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _circles_report(graph, why, circles):
    return [f'{a} -> {b}: {why[(a, b)][0]}' for c in circles for a in c for b in graph[a]
            if b in c]


def test_no_import_circle_between_domain_rooms_and_core():
    graph, why, _ = room_graph()
    domain = {a: {b for b in bs if b.split('.')[0] not in ADAPTERS}
              for a, bs in graph.items() if a.split('.')[0] not in ADAPTERS}
    circles = cycles(domain)
    detail = _circles_report(domain, why, circles)
    assert not circles, f'import circles between rooms {circles}; break one arrow of: {detail}'


@pytest.mark.xfail(strict=True, reason='issue 32, still open: nodes/common.py and client/graph.py '
                   'import tools/ (claims, processes) while tools/ imports nodes/ and client/; '
                   'when the shared code moves down, this passes: drop the mark')
def test_no_import_circle_between_any_rooms():
    graph, why, _ = room_graph()
    circles = cycles(graph)
    detail = _circles_report(graph, why, circles)
    assert not circles, f'import circles between rooms {circles}; break one arrow of: {detail}'


def test_no_arrow_from_a_domain_room_or_core_up_to_the_adapters():
    graph, why, _ = room_graph()
    up = [why[(a, b)][0] for a in sorted(graph) for b in sorted(graph[a])
          if a.split('.')[0] not in ADAPTERS and b in ADAPTERS]
    assert not up, (f'a domain room or core/ imports an adapter (nodes/cli/tools/client/testing): '
                    f'{up}; move the shared code down into a room')


def test_the_ground_room_imports_no_other_room():
    graph, why, _ = room_graph()
    assert not graph.get('core'), (f'core/ (the ground room: {sorted(GROUND)}) imports '
                                   f'{[why[("core", b)][0] for b in sorted(graph["core"])]}; '
                                   f'the ground room stands on nothing')


def test_the_checker_sees_a_circle_and_an_arrow_up():
    """The checker's own parts on a known graph: a circle a -> b -> a is found, a line is not."""
    assert cycles({'a': {'b'}, 'b': {'a'}, 'c': {'a'}}) == [['a', 'b']]
    assert cycles({'a': {'b'}, 'b': {'c'}}) == []
    assert room_of('mo2mo_ros.core.motion') == 'core'
    assert room_of('mo2mo_ros.core.replay') == 'core.replay'
    assert room_of('mo2mo_ros.bags.reader') == 'bags'
    probe = PACKAGE / 'bags' / 'probe.py'    # a path in the package, parsed, never written
    tree = ast.parse('from ..nodes import common\nimport mo2mo_ros.tools.x\n'
                     'def f():\n    from . import reader\n')
    assert imports_of(probe, tree) == {'mo2mo_ros.nodes.common', 'mo2mo_ros.tools.x',
                                       'mo2mo_ros.bags.reader'}


def top_level_names(tree: ast.Module) -> set[str]:
    """The classes, functions and constants a module defines at its top level."""
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def test_each_seam_is_defined_once_in_its_room():
    """control/ holds the law (law.py) and the loop owner (loop.py), translators/ the seam and the
    GAN (gan/); core/ no longer has them."""
    where = {name: [] for name in HOMES}
    for path in sorted(PACKAGE.rglob('*.py')):
        for name in top_level_names(ast.parse(path.read_text(encoding='utf-8'), str(path))) & set(HOMES):
            where[name].append(path.relative_to(PACKAGE).as_posix())
    wrong = {name: found for name, found in where.items() if found != [HOMES[name]]}
    assert not wrong, (f'defined elsewhere than its room, or twice: {wrong}; '
                       f'its one home is {[HOMES[n] for n in wrong]}')
    left = {f'core/{old}': new for old, new in MOVED_OUT_OF_CORE.items() if (PACKAGE / 'core' / old).exists()}
    assert not left, f'core/ still has {left}: it moved to its room; delete it (no shim), import the new path'


def test_the_seam_checker_sees_a_definition():
    tree = ast.parse('X = 1\nY: int = 2\nclass A:\n    B = 3\ndef f():\n    C = 4\n')
    assert top_level_names(tree) == {'X', 'Y', 'A', 'f'}


def eager_imports(path: Path, tree: ast.Module) -> set[str]:
    """What importing the module runs: its imports outside function bodies (and outside `if
    TYPE_CHECKING:`), absolute; a third-party one by its top-level name ('torch')."""
    found, todo = set(), list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            continue
        if isinstance(node, ast.If) and 'TYPE_CHECKING' in ast.unparse(node.test):
            todo.extend(node.orelse)
            continue
        if isinstance(node, ast.Import):
            found.update(a.name if a.name.startswith('mo2mo_ros') else a.name.split('.')[0]
                         for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = import_target(path, node)
            if target.split('.')[0] != 'mo2mo_ros':
                found.add(target.split('.')[0])
                continue
            found.add(target)
            found.update(f'{target}.{a.name}' for a in node.names)
        todo.extend(ast.iter_child_nodes(node))
    return found


def module_file(module: str) -> Path | None:
    """The file of a mo2mo_ros module ('mo2mo_ros.a.b'), None for a name that is no module."""
    stem = PACKAGE.parent.joinpath(*module.split('.'))
    for candidate in (stem / '__init__.py', stem.with_suffix('.py')):
        if candidate.is_file():
            return candidate
    return None


def eager_closure(module: str) -> tuple[set[str], dict]:
    """({third-party top-level names imported}, {name: the mo2mo_ros module that imports it}) of
    importing `module`: its parents' __init__ first, then its eager imports, followed."""
    outside, by, seen = set(), {}, set()
    todo = [module]
    while todo:
        name = todo.pop()
        parts = name.split('.')
        for k in range(1, len(parts) + 1):
            current = '.'.join(parts[:k])
            path = module_file(current)
            if current in seen or path is None:
                continue
            seen.add(current)
            for target in eager_imports(path, ast.parse(path.read_text(encoding='utf-8'), str(path))):
                if target.split('.')[0] == 'mo2mo_ros':
                    todo.append(target)
                else:
                    outside.add(target)
                    by.setdefault(target, current)
    return outside, by


@pytest.mark.parametrize('room', LIGHT_ROOMS)
def test_a_light_room_opens_without_torch(room):
    outside, by = eager_closure(room)
    assert 'torch' not in outside, (f'importing {room} imports torch (eagerly, in {by["torch"]}); '
                                    f'import it inside the function that needs it (as translators.builtin '
                                    f'does for a GAN)')


def test_the_light_checker_sees_an_eager_import():
    probe = PACKAGE / 'translators' / 'probe.py'    # a path in the package, parsed, never written
    tree = ast.parse('import torch.nn\nfrom .gan import networks\nfrom typing import TYPE_CHECKING\n'
                     'if TYPE_CHECKING:\n    import numpy\n'
                     'def f():\n    import safetensors\n')
    assert eager_imports(probe, tree) == {'torch', 'mo2mo_ros.translators.gan',
                                          'mo2mo_ros.translators.gan.networks', 'typing'}
    # the GAN's own networks module is torch through and through: the closure finds it
    assert 'torch' in eager_closure('mo2mo_ros.translators.gan.networks')[0]

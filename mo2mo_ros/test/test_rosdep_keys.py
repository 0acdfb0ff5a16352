"""Every dependency key of the package.xml files resolves, and every third-party import is declared.

`rosdep install --from-paths src` needs each key of each package.xml to be one of: a package of
the workspace, a ROS package of Jazzy (here: registered in the ament index of the Jazzy wheels),
or a rosdep key of rosdistro's base.yaml / python.yaml (the snapshot in
../shared/reference/rosdep/) that resolves on Jazzy's platform, Ubuntu Noble; a `*-pip` key must
be pip-installed by python.yaml. Packages with no key at all are named in a `pip-only:` comment
of package.xml and pinned in requirements.txt, as are the pip packages of the `*-pip` keys.

Each top-level import (and importlib.metadata.distribution('...')) of mo2mo_ros/ must be covered
by a depend/exec_depend key or the pip-only list; those of test/ may be test_depends as well.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass, field
import importlib.metadata
import json
from pathlib import Path
import re
import sys
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_packages_with_prefixes
import pytest
import yaml

PACKAGE = Path(__file__).resolve().parents[1]   # the mo2mo_ros package folder
REPO = PACKAGE.parent                           # the repository: mo2mo_ros/ and mo2mo_msgs/ side by side
KEY_FILES = REPO.parent / 'shared' / 'reference' / 'rosdep'
MANIFESTS = [PACKAGE / 'package.xml', REPO / 'mo2mo_msgs' / 'package.xml']
OS_NAME, OS_VERSION = 'ubuntu', 'noble'   # Jazzy's tier-1 platform
RUN_TAGS = {'depend', 'exec_depend'}
ALL_TAGS = RUN_TAGS | {'build_depend', 'build_export_depend', 'buildtool_depend',
                       'buildtool_export_depend', 'test_depend', 'doc_depend'}
INSTALLERS = {'apt', 'pip', 'source', 'npm', 'gem', 'cargo'}


def canonical(name: str) -> str:
    return re.sub(r'[-_.]+', '-', name).lower()


@dataclass
class Manifest:
    name: str
    keys: dict[str, set[str]] = field(default_factory=dict)   # key -> tags it appears under
    pip_only: list[str] = field(default_factory=list)


def read_manifest(text: str) -> Manifest:
    root = ET.fromstring(text)
    manifest = Manifest(root.findtext('name'))
    for element in root:
        if element.tag in ALL_TAGS:
            manifest.keys.setdefault(element.text.strip(), set()).add(element.tag)
    for comment in re.findall(r'<!--(.*?)-->', text, re.S):
        match = re.match(r'\s*pip-only:([^\n]*)', comment)
        if match:
            manifest.pip_only += [n for n in re.split(r'[,\s]+', match.group(1)) if n]
    return manifest


#: What the checks need of the key files, for Ubuntu Noble: every key with its Noble rule and the
#: pip packages it names on any platform (noble_table). Used where the snapshot is not beside the
#: repository (a clean clone elsewhere); checked equal to the snapshot where it is.
NOBLE_TABLE = PACKAGE / 'test' / 'data' / 'rosdep_noble.json'


def load_snapshot() -> tuple[dict, dict] | None:
    if not KEY_FILES.is_dir():
        return None
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
    base, python = (yaml.load((KEY_FILES / f).read_text(), Loader=loader) for f in ('base.yaml', 'python.yaml'))
    return base, python


def noble_table(rules: dict) -> dict:
    """Each key's definition reduced to what resolve() and pip_names() read."""
    table = {}
    for key, entry in rules.items():
        reduced, resolved = {}, resolve(entry)
        if resolved:
            installer, packages = resolved
            reduced[OS_NAME] = packages if installer == 'apt' else {installer: {'packages': packages}}
        if pip_names(entry):
            reduced['any_platform'] = {'pip': {'packages': sorted(pip_names(entry))}}
        table[key] = reduced
    return table


def load_rules() -> tuple[dict, dict]:
    snapshot = load_snapshot()
    if snapshot is not None:
        return snapshot
    data = json.loads(NOBLE_TABLE.read_text())
    return data['base'], data['python']


def test_the_noble_table_is_the_snapshot_reduced():
    snapshot = load_snapshot()
    if snapshot is None:
        pytest.skip(f'no snapshot at {KEY_FILES}: the checks ran on {NOBLE_TABLE.name}')
    data = json.loads(NOBLE_TABLE.read_text())
    assert data['base'] == noble_table(snapshot[0]) and data['python'] == noble_table(snapshot[1]), \
        f'regenerate {NOBLE_TABLE} from {KEY_FILES}'


def resolve(entry) -> tuple[str, list[str]] | None:
    """(installer, packages) of a rosdep key's definition on Ubuntu Noble, None if it has none."""
    if not isinstance(entry, dict):
        return None
    rule = entry.get(OS_NAME)
    if isinstance(rule, dict) and not set(rule) & INSTALLERS:   # per-release rules
        rule = rule.get(OS_VERSION, rule.get('*'))
    if isinstance(rule, list):
        return 'apt', rule
    if isinstance(rule, dict) and set(rule) & INSTALLERS:
        installer = next(i for i in rule if i in INSTALLERS)
        spec = rule[installer]
        return installer, list(spec.get('packages', []) if isinstance(spec, dict) else spec or [])
    return None


def pip_names(entry) -> set[str]:
    """Every pip package a key's definition names, on any platform."""
    found = set()
    if isinstance(entry, dict):
        for key, value in entry.items():
            if key == 'pip' and isinstance(value, dict):
                found |= {canonical(p) for p in value.get('packages', [])}
            else:
                found |= pip_names(value)
    return found


def pinned_requirements() -> set[str]:
    return {canonical(line.split('==')[0].split('[')[0]) for line in
            (REPO / 'requirements.txt').read_text().splitlines() if '==' in line and not line.startswith('#')}


def key_problems(manifests: list[Manifest], base: dict, python: dict, ros_packages: set[str]) -> list[str]:
    """Why each unresolvable key would make `rosdep install` fail (empty: all resolve)."""
    own = {m.name for m in manifests}
    rules = {**base, **python}
    pinned = pinned_requirements()
    problems = []
    for manifest in manifests:
        for key in manifest.keys:
            where = f'{manifest.name}: {key}'
            if key in own or key in ros_packages:
                continue
            if key not in rules:
                problems.append(f'{where} is neither a rosdep key nor a ROS package of Jazzy')
                continue
            resolved = resolve(rules[key])
            if resolved is None:
                problems.append(f'{where} has no rule for {OS_NAME}:{OS_VERSION}')
            elif key.endswith('-pip') and (key not in python or resolved[0] != 'pip'):
                problems.append(f'{where} is a -pip key without a pip rule in python.yaml')
            elif resolved[0] == 'pip' and not {canonical(p) for p in resolved[1]} <= pinned:
                problems.append(f'{where}: pip package(s) {resolved[1]} not pinned in requirements.txt')
        for name in manifest.pip_only:
            keys = sorted(k for k, v in rules.items() if canonical(name) in pip_names(v))
            if keys:
                problems.append(f'{manifest.name}: pip-only {name} has rosdep key(s) {keys}: use one')
            if canonical(name) not in pinned:
                problems.append(f'{manifest.name}: pip-only {name} is not pinned in requirements.txt')
    return problems


def third_party_imports(folder: Path, local: set[str], siblings: bool = False) -> dict[str, set[str]]:
    """Top-level module (or distribution) name -> files of folder that import (or load) it.

    siblings: modules beside the importing file, in folder itself (pytest puts test/ on sys.path,
    so test/red_team/ imports test_cli) and in the repository's bench/ (which tests put on
    sys.path) are local.
    """
    local_dirs = [folder, folder.parents[1] / 'bench']
    found: dict[str, set[str]] = {}
    for path in sorted(folder.rglob('*.py')):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names, imported = [], True
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            elif (isinstance(node, ast.Call) and getattr(node.func, 'attr', getattr(node.func, 'id', None))
                  == 'distribution' and node.args and isinstance(node.args[0], ast.Constant)):
                names, imported = [node.args[0].value], False
            for name in names:
                top = name.split('.')[0]
                if top in sys.stdlib_module_names or top in local or top == '__future__':
                    continue
                if imported and siblings and any((where / f'{top}.py').exists()
                                                 for where in [path.parent, *local_dirs]):
                    continue
                found.setdefault(top, set()).add(str(path.relative_to(folder.parent)))
    return found


def undeclared(imports: dict[str, set[str]], keys: set[str], pip_only: list[str], rules: dict,
               ros_packages: set[str], distributions: dict[str, list[str]]) -> list[str]:
    """Imports that no key covers: a ROS package by its name, anything else by a key whose name
    (python3-NAME, NAME-pip) or pip packages match the module or its distribution."""
    covered = {canonical(n) for n in pip_only}
    for key in keys:
        covered.add(canonical(re.sub(r'^python3-|-pip$', '', key)))
        covered |= pip_names(rules.get(key))
    missing = []
    for module, files in sorted(imports.items()):
        if module in ros_packages:
            ok = module in keys
        else:
            ok = bool({canonical(n) for n in [module, *distributions.get(module, [])]} & covered)
        if not ok:
            missing.append(f'{module} (imported by {", ".join(sorted(files))})')
    return missing


@pytest.fixture(scope='module')
def world():
    base, python = load_rules()
    manifests = [read_manifest(p.read_text()) for p in MANIFESTS]
    ros_packages = set(get_packages_with_prefixes()) | {m.name for m in manifests}
    own_python = {'mo2mo_ros'}
    return dict(base=base, python=python, rules={**base, **python}, manifests=manifests,
                ros_packages=ros_packages, distributions=importlib.metadata.packages_distributions(),
                package_imports=third_party_imports(PACKAGE / 'mo2mo_ros', own_python),
                test_imports=third_party_imports(PACKAGE / 'test', own_python, siblings=True))


def run_keys(manifest: Manifest) -> set[str]:
    return {k for k, tags in manifest.keys.items() if tags & RUN_TAGS}


def test_every_key_resolves(world):
    problems = key_problems(world['manifests'], world['base'], world['python'], world['ros_packages'])
    assert not problems, '\n'.join(problems)


def test_every_third_party_import_is_declared(world):
    manifest = world['manifests'][0]
    assert manifest.name == 'mo2mo_ros'
    args = (world['rules'], world['ros_packages'], world['distributions'])
    missing = undeclared(world['package_imports'], run_keys(manifest), manifest.pip_only, *args)
    assert not missing, 'not a depend/exec_depend of package.xml: ' + '; '.join(missing)
    missing = undeclared(world['test_imports'], set(manifest.keys), manifest.pip_only, *args)
    assert not missing, 'not declared in package.xml: ' + '; '.join(missing)


def test_the_scan_sees_the_imports_it_must_see(world):
    assert {'rclpy', 'mo2mo_msgs', 'numpy', 'torch', 'mujoco', 'mcap', 'PIL', 'safetensors', 'dtaidistance',
            'builtin_interfaces'} <= set(world['package_imports'])
    assert {'pytest', 'rosbags', 'mcap_ros2'} <= set(world['test_imports'])


def test_the_scan_finds_imports_and_loaded_distributions(tmp_path):
    (tmp_path / 'pkg').mkdir()
    (tmp_path / 'pkg' / 'helper.py').write_text('')
    (tmp_path / 'pkg' / 'a.py').write_text(
        'import os, json\nfrom . import helper\nimport helper\nfrom PIL import Image\nimport mo2mo_ros.core\n'
        'def f():\n    import dtaidistance.dtw\n    return importlib.metadata.distribution("kanjivg")\n')
    assert third_party_imports(tmp_path / 'pkg', {'mo2mo_ros'}, siblings=True) == {
        'PIL': {'pkg/a.py'}, 'dtaidistance': {'pkg/a.py'}, 'kanjivg': {'pkg/a.py'}}
    assert set(third_party_imports(tmp_path / 'pkg', {'mo2mo_ros'})) == {'PIL', 'dtaidistance', 'kanjivg', 'helper'}


def test_the_import_check_fails_for_each_import_whose_declaration_goes(world):
    """Dropping the declaration that covers an import makes the check report exactly that import."""
    manifest = world['manifests'][0]
    args = (world['rules'], world['ros_packages'], world['distributions'])
    imports = world['package_imports']
    keys, pip_only = run_keys(manifest), manifest.pip_only
    assert not undeclared(imports, keys, pip_only, *args)
    reported = set()
    for key in keys:
        reported |= {m.split()[0] for m in undeclared(imports, keys - {key}, pip_only, *args)}
    for name in pip_only:
        reported |= {m.split()[0] for m in undeclared(imports, keys, [n for n in pip_only if n != name], *args)}
    assert reported == set(imports)
    assert undeclared({'dtaidistance': {'x.py'}}, keys, [], *args) == ['dtaidistance (imported by x.py)']


def test_the_key_check_catches_what_the_issue_found(world):
    """python3-mcap-pip is no rosdep key; a ROS package must exist in Jazzy; -pip keys need pip."""
    bad = read_manifest('<package format="3"><name>probe</name><exec_depend>python3-mcap-pip</exec_depend>'
                        '<depend>no_such_ros_pkg</depend><exec_depend>python3-numpy</exec_depend>'
                        '<!-- pip-only: Pillow, not-pinned-anywhere --></package>')
    problems = key_problems([bad], world['base'], world['python'], world['ros_packages'])
    assert any('python3-mcap-pip is neither' in p for p in problems), problems
    assert any('no_such_ros_pkg is neither' in p for p in problems), problems
    assert any('pip-only Pillow has rosdep key(s)' in p and 'python3-pil' in p for p in problems), problems
    assert any('not-pinned-anywhere is not pinned' in p for p in problems), problems
    assert not any('python3-numpy' in p for p in problems), problems
    assert resolve({'ubuntu': {'noble': None, '*': ['x']}}) is None
    assert resolve({'ubuntu': {'pip': {'packages': ['x']}}}) == ('pip', ['x'])

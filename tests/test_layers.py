"""The layering rules of docs/architecture.md, checked on every module of the tree.

Imports are read from the source (every ``import`` statement, at module level or inside a
function, so a lazy import counts) and, for the core, also observed by importing each
module in a fresh interpreter.
"""

import ast
import os
import subprocess
import sys

from conftest import REPO
import pytest

# source folder -> import name (setup.py maps sim/ and msg_bridge/ to these)
ROOTS = {'smc_ros': 'smc_ros', 'sim': 'smc_sim', 'msg_bridge': 'smc_msg_bridge'}
ROS = ('rclpy', 'rosidl_runtime_py', 'rosgraph_msgs', 'rcl_interfaces', 'builtin_interfaces')
CORE = ('smc_ros.config', 'smc_ros.perception', 'smc_ros.models')


def _modules():
    """{module name: path} for every Python module of the three packages."""
    out = {}
    for folder, name in ROOTS.items():
        base = os.path.join(REPO, folder)
        for dirpath, dirnames, files in os.walk(base):
            dirnames[:] = [d for d in dirnames if d != '__pycache__']
            for f in files:
                if f.endswith('.py'):
                    rel = os.path.relpath(os.path.join(dirpath, f), base)[:-3].split(os.sep)
                    if rel[-1] == '__init__':
                        rel = rel[:-1]
                    out['.'.join([name, *rel])] = os.path.join(dirpath, f)
    return out


MODULES = _modules()


def _imports(module, path):
    """Absolute names of everything ``module`` imports, anywhere in its body."""
    package = module if path.endswith('__init__.py') else module.rpartition('.')[0]
    names = set()
    for node in ast.walk(ast.parse(open(path).read(), path)):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split('.')
                base = '.'.join(parts[:len(parts) - node.level + 1])
                target = f'{base}.{node.module}' if node.module else base
            else:
                target = node.module
            names.add(target)
            names.update(f'{target}.{a.name}' for a in node.names)   # 'from . import x'
    return names


def _is_ros(name):
    top = name.split('.')[0]
    return top in ROS or top.endswith('_msgs') or top.endswith('_srvs')


def _ours(names):
    """The modules of ours among ``names`` (a 'from pkg import x' may name a module)."""
    return {n for n in names if n in MODULES}


def _is_core(module):
    return any(module == c or module.startswith(c + '.') for c in CORE)


def test_the_tree_has_the_folders_of_the_loop():
    for pkg in ('smc_ros.perception', 'smc_ros.models', 'smc_ros.studies', 'smc_ros.nodes'):
        assert pkg in MODULES, pkg
    assert sum(_is_core(m) for m in MODULES) >= 10


@pytest.mark.parametrize('module', sorted(m for m in MODULES if _is_core(m)))
def test_core_module_imports_no_ros_no_bridge_no_sim(module):
    bad = sorted(n for n in _imports(module, MODULES[module])
                 if _is_ros(n) or n.split('.')[0] in ('smc_msg_bridge', 'smc_sim')
                 or (n.startswith('smc_ros.') and n in MODULES and not _is_core(n)))
    assert not bad, f'{module} imports {bad}'


def test_importing_every_core_module_loads_no_ros():
    core = sorted(m for m in MODULES if _is_core(m))
    code = ('import importlib, sys\n'
            f'for m in {core!r}:\n'
            '    importlib.import_module(m)\n'
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "smc_sim", '
            '"smc_msg_bridge") or m.split(".")[0].endswith("_msgs"))\n'
            'print(*bad); sys.exit(1 if bad else 0)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd='/')
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.parametrize('module', sorted(m for m in MODULES if m.startswith('smc_sim')
                                          and m != 'smc_sim.node'))
def test_the_world_imports_neither_ros_nor_the_core(module):
    bad = sorted(n for n in _imports(module, MODULES[module])
                 if _is_ros(n) or n.split('.')[0] in ('smc_ros', 'smc_msg_bridge'))
    assert not bad, f'{module} imports {bad}'


@pytest.mark.parametrize('module', sorted(m for m in MODULES if m.startswith('smc_msg_bridge')))
def test_the_bridge_takes_only_the_cores_plain_types(module):
    # msg_bridge/__init__.py: 'observation' takes smc_ros.perception.observation (the plain
    # types it converts); no other module of the bridge imports anything of the core
    allowed = {'smc_ros.perception.observation'} if module.endswith('.observation') else set()
    ours = {n for n in _imports(module, MODULES[module])
            if n.split('.')[0] in ('smc_ros', 'smc_sim')}
    ours = {n for n in ours if n in MODULES or n.rpartition('.')[0] not in MODULES}
    assert ours <= allowed, f'{module} imports {sorted(ours - allowed)}'


def test_no_import_circle_anywhere():
    # an edge to one's own package is not one: Python loads a package before its modules
    graph = {m: {n for n in _ours(_imports(m, p)) if not (m + '.').startswith(n + '.')}
             for m, p in MODULES.items()}
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = 'open'
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 'open':
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n, stack)
        stack.pop()
        state[m] = 'done'

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
    assert not cycles, ' ; '.join(' -> '.join(c) for c in cycles)


def test_the_two_copies_of_the_config_helpers_are_equal():
    # the world may not import the core, so it carries its own spec/validate_fields
    import inspect

    from smc_ros import config
    from smc_sim import world
    for name in ('spec', 'validate_fields'):
        assert inspect.getsource(getattr(config, name)) == \
            inspect.getsource(getattr(world, name)), name

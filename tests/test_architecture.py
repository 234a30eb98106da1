"""The house rules of issue 11, checked: dependency contract, no cycles, no private imports.

* The layer contract is import-linter's (``.importlinter`` at the repository root, run with
  ``lint-imports``): delay_plant <- delay_controller <- delay_tools, and inside delay_tools
  cli -> bench -> papers -> launch / design -> lmi -> dde / analysis -> loop / bags.
* No import cycle among the project's modules, counting imports inside functions (grimp's graph,
  the one import-linter builds, includes them).
* No module imports another module's ``_private`` names (``from x import _y``).
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('delay_plant', 'delay_controller', 'delay_tools')
SOURCES = [ROOT / 'ros_ws' / 'src' / pkg for pkg in PACKAGES]


def _lint_imports() -> str:
    exe = Path(sys.executable).with_name('lint-imports')
    return str(exe) if exe.exists() else (shutil.which('lint-imports') or 'lint-imports')


def test_import_linter_contracts_hold() -> None:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([*map(str, SOURCES), env.get('PYTHONPATH', '')])
    proc = subprocess.run([_lint_imports(), '--config', str(ROOT / '.importlinter'),
                           '--no-cache'], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    assert 'Contracts: 3 kept, 0 broken' in proc.stdout, proc.stdout[-2000:]


def _graph() -> grimp.ImportGraph:
    return grimp.build_graph(*PACKAGES, include_external_packages=False, cache_dir=None)


def test_no_import_cycle_counting_imports_inside_functions() -> None:
    graph = _graph()
    cycles = set()
    for module in sorted(graph.modules):
        for imported in graph.find_modules_directly_imported_by(module):
            back = graph.find_shortest_chain(importer=imported, imported=module)
            if back:
                cycles.add(tuple(sorted(back)))
    assert not cycles, '\n'.join(' -> '.join(c) for c in sorted(cycles))


def _modules() -> list[tuple[str, Path]]:
    out = []
    for src in SOURCES:
        for path in sorted(src.rglob('*.py')):
            rel = path.relative_to(src)
            if rel.parts[0] in ('test', 'build', 'install'):
                continue
            out.append(('.'.join(rel.with_suffix('').parts), path))
    return out


def test_no_module_imports_another_modules_private_names() -> None:
    offenders = []
    for name, path in _modules():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                    and node.module.split('.')[0] in PACKAGES and node.module != name:
                offenders += [f'{name} imports {node.module}.{a.name}' for a in node.names
                              if a.name.startswith('_') and not a.name.startswith('__')]
    assert not offenders, '\n'.join(offenders)


@pytest.mark.parametrize('package', PACKAGES)
def test_every_module_imports(package: str) -> None:
    """Nothing is left pointing at a module the re-layout moved."""
    import importlib
    import pkgutil
    root = importlib.import_module(package)
    failures = []
    for info in pkgutil.walk_packages(root.__path__, f'{package}.'):
        if info.name.rsplit('.', 1)[-1] == '__main__':
            continue
        try:
            importlib.import_module(info.name)
        except Exception as exc:  # noqa: BLE001 - report every module that fails
            failures.append(f'{info.name}: {exc!r}')
    assert not failures, '\n'.join(failures)

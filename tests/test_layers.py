"""The packages are layers that point one way, bottom to top: ``berry_env`` (the envs),
``baselines`` (the paper's controller, the Harvest controller, the privileged oracle),
``agents`` (policies: what acts, what measures, what trains) and ``berry_cli`` (the ``berry``
command).  A package imports only the ones below it; inside ``agents`` the same holds of
``agents.inference`` < ``agents.evaluation`` < ``agents.training``; no module of ``agents``
takes part in an import circle; and no module imports another module's private (leading
underscore) name.  All are read from the source, so an import inside a function counts as much
as one at the top of a file."""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("berry_env", "baselines", "agents", "berry_cli")
"""Bottom to top."""


def _python_files() -> list[Path]:
    files = []
    for package in LAYERS:
        files += sorted(p for p in (ROOT / package).rglob("*.py") if "__pycache__" not in p.parts)
    return files


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _imports(path: Path) -> tuple:
    """(line, module imported from or imported, names imported from it or None, source text) for
    every import statement of ``path``, wherever it is, relative ones resolved; and for every
    ``importlib.import_module("...")`` / ``__import__("...")`` of a constant name.  Each file is
    read once per ``ROOT`` (the checks below all walk the same files)."""
    return _imports_under(ROOT, path)


@functools.lru_cache(maxsize=None)
def _imports_under(root: Path, path: Path) -> tuple:
    return tuple(_scan_imports(path))


def _scan_imports(path: Path):
    source = path.read_text(encoding="utf-8")
    tree = ast.parse(source, str(path))
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, None, ast.get_source_segment(source, node)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield node.lineno, target, [a.name for a in node.names], ast.get_source_segment(source, node)
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None
            if name in ("import_module", "__import__"):
                yield node.lineno, node.args[0].value, None, ast.get_source_segment(source, node)


AGENT_LAYERS = ("agents.inference", "agents.evaluation", "agents.training")
"""Inside ``agents``, bottom to top: what acts, what measures, what makes policies."""


def _agent_layer_of(module: str) -> int | None:
    return next((k for k, layer in enumerate(AGENT_LAYERS) if module == layer or module.startswith(layer + ".")), None)


def _layer_of(module: str) -> int | None:
    top = module.split(".")[0]
    return LAYERS.index(top) if top in LAYERS else None


def test_the_packages_exist():
    for package in LAYERS:
        assert (ROOT / package / "__init__.py").is_file(), package
    assert len(_python_files()) > 20


def _upward_imports(layer_of, layers: tuple[str, ...]) -> list[str]:
    """Every import, as 'file:line: ...', of a module into a layer of ``layers`` above its own
    (``layer_of(module)``: its index, None outside them)."""
    problems = []
    for path in _python_files():
        own = layer_of(_module_name(path))
        if own is None:
            continue
        for line, target, _names, text in _imports(path):
            layer = layer_of(target)
            if layer is not None and layer > own:
                problems.append(f"{path.relative_to(ROOT)}:{line}: {layers[own]} imports {layers[layer]} "
                                f"(above it): {text}")
    return problems


def test_no_package_imports_a_package_above_it():
    problems = _upward_imports(_layer_of, LAYERS)
    assert not problems, "imports that point up the layers " + " < ".join(LAYERS) + ":\n" + "\n".join(problems)


def test_inside_agents_inference_evaluation_and_training_import_downwards_only():
    problems = _upward_imports(_agent_layer_of, AGENT_LAYERS)
    assert not problems, "imports that point up the layers " + " < ".join(AGENT_LAYERS) + ":\n" + "\n".join(problems)


def _agent_import_graph() -> dict[str, set[str]]:
    """Module of ``agents`` -> the modules of ``agents`` it imports (a name imported from a package
    counts as its submodule where there is one)."""
    modules = {_module_name(p): p for p in _python_files() if _module_name(p).split(".")[0] == "agents"}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        for _line, target, names, _text in _imports(path):
            for name in names or [None]:
                dotted = f"{target}.{name}" if name else target
                hit = dotted if dotted in modules else target if target in modules else None
                if hit is not None and hit != module:
                    graph[module].add(hit)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan's algorithm), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_no_import_circle_inside_agents():
    cycles = _cycles(_agent_import_graph())
    assert not cycles, "modules of agents that import each other in a circle:\n" + "\n".join(map(str, cycles))


def test_the_circle_check_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_a_private_name():
    problems = []
    for path in _python_files():
        for line, target, names, text in _imports(path):
            if target == "__future__":
                continue
            where = f"{path.relative_to(ROOT)}:{line}"
            private_parts = [p for p in target.split(".")[1:] if _is_private(p)]
            if private_parts:
                problems.append(f"{where}: imports the private module {target!r}: {text}")
            for name in names or []:
                if _is_private(name):
                    problems.append(f"{where}: imports the private name {name!r} of {target!r}: {text}")
    assert not problems, "imports of private names:\n" + "\n".join(problems)


def test_the_checks_see_imports_inside_functions_and_relative_ones(tmp_path, monkeypatch):
    """The checks above catch what they are meant to, in a stand-in tree."""
    (tmp_path / "berry_env" / "sub").mkdir(parents=True)
    for package in LAYERS[1:]:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "berry_env" / "__init__.py").write_text("")
    (tmp_path / "berry_env" / "sub" / "__init__.py").write_text("")
    (tmp_path / "berry_env" / "sub" / "m.py").write_text(
        "from __future__ import annotations\n"
        "from . import __version__\n"
        "def f():\n"
        "    from agents.evaluation import evaluate\n"
        "    import berry_cli.cli\n"
        "    from ..x import _hidden\n"
        "    import importlib\n"
        "    importlib.import_module('baselines.oracle')\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    found = [(line, target, names) for line, target, names, _ in _imports(tmp_path / "berry_env" / "sub" / "m.py")]
    assert (2, "berry_env.sub", ["__version__"]) in found
    assert (6, "berry_env.x", ["_hidden"]) in found
    ups = {target for _, target, _ in found if (_layer_of(target) or 0) > 0}
    assert ups == {"agents.evaluation", "berry_cli.cli", "baselines.oracle"}
    try:
        test_no_package_imports_a_package_above_it()
    except AssertionError as exc:
        assert "berry_env/sub/m.py:4: berry_env imports agents" in str(exc)
    else:
        raise AssertionError("an upward import inside a function went unseen")
    try:
        test_no_module_imports_a_private_name()
    except AssertionError as exc:
        assert "berry_env/sub/m.py:6: imports the private name '_hidden'" in str(exc)
        assert "__version__" not in str(exc) and "__future__" not in str(exc)
    else:
        raise AssertionError("a private import went unseen")


def test_importing_berry_env_imports_no_layer_above_and_no_learning_library():
    code = (
        "import sys, berry_env\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('agents', 'baselines', 'berry_cli', 'torch', 'stable_baselines3', 'ray', 'yaml'))\n"
        "assert not bad, bad\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]

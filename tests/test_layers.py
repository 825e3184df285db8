"""The import graph of ``vfi_jax`` is layered and has no circle (issue 34; DESIGN.md).

Every module of the package is read with ``ast`` (nothing is imported), and every import of a
``vfi_jax`` module — at the top of a file or inside a function — is an edge. A module may import
only from its own layer or a lower one, and the graph of modules must be acyclic. Modules beside
each other on one layer (the planner and ``sim``) may not import each other either: see
``APART``. A new module must be given a layer here, or this test fails naming it.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "vfi_jax"

# Lowest first. A name covers the module and, if it is a package, everything under it unless a
# longer name says otherwise (``vfi_jax.config`` is the schema; its loaders sit higher).
LAYERS: list[tuple[str, ...]] = [
    ("vfi_jax.dq", "vfi_jax.machine", "vfi_jax.devices", "vfi_jax.batching", "vfi_jax.config",
     "vfi_jax.config.schema"),
    ("vfi_jax.geometry", "vfi_jax.robot", "vfi_jax.environment", "vfi_jax.guide", "vfi_jax.qp", "vfi_jax.search"),
    ("vfi_jax.support", "vfi_jax.constraints", "vfi_jax.torques"),
    ("vfi_jax.posture",),
    ("vfi_jax.scenario", "vfi_jax.plan", "vfi_jax.scenes"),
    ("vfi_jax.config.robot", "vfi_jax.config.planner", "vfi_jax.config.scenario"),
    ("vfi_jax.planner", "vfi_jax.pool", "vfi_jax.sim", "vfi_jax.baselines"),
    ("vfi_jax.cli", "vfi_jax.plot", "vfi_jax.stats", "vfi_jax.analysis", "vfi_jax.runs", "vfi_jax.api",
     "vfi_jax.experiment", "vfi_jax"),
]
APART = [("vfi_jax.planner", "vfi_jax.sim"), ("vfi_jax.pool", "vfi_jax.sim"),
         ("vfi_jax.baselines", "vfi_jax.sim")]  # same layer, never importing each other
# (vfi_jax.pool imports the planner beside it: it drives the planner's pieces; so does vfi_jax.baselines)


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The vfi_jax modules that ``name`` imports anywhere in its file."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            # ``from pkg import mod`` imports the module pkg.mod when it exists
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # a name inside a module: its module
                t = t.rpartition(".")[0]
            if t.startswith("vfi_jax") and t != name:
                found.add(t)
    return found


def _layer(name: str) -> int | None:
    best, level = -1, None
    for i, names in enumerate(LAYERS):
        for n in names:
            covers = name == n or (n != "vfi_jax" and name.startswith(n + "."))  # the root: its __init__ only
            if covers and len(n) > best:
                best, level = len(n), i
    return level


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


GRAPH = {n: _imports(n, p, set(_modules())) for n, p in _modules().items()}


def test_every_module_has_a_layer():
    missing = [n for n in GRAPH if _layer(n) is None]
    assert not missing, f"give these modules a layer in tests/test_layers.py: {missing}"


def test_no_upward_import():
    upward = [f"{a} (layer {_layer(a)}) imports {b} (layer {_layer(b)})"
              for a, targets in GRAPH.items() for b in sorted(targets)
              if None not in (_layer(a), _layer(b)) and _layer(b) > _layer(a)]
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_apart():
    crossing = [f"{a} imports {b}" for a, targets in GRAPH.items() for b in targets
                for x, y in APART for p, r in ((x, y), (y, x)) if _within(a, p) and _within(b, r)]
    assert not crossing, "\n".join(crossing)


def _circle(graph: dict[str, set[str]]) -> list[str] | None:
    """The first import circle of ``graph`` (module -> imported modules) as a path, or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_no_import_circle():
    circle = _circle(GRAPH)
    assert circle is None, "import circle: " + " -> ".join(circle or [])


def test_the_circle_check_finds_a_circle():
    assert _circle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert _circle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_the_check_sees_an_upward_import(tmp_path):
    """The reader finds function-level and relative imports (so the tests above can fail)."""
    pkg = tmp_path / "vfi_jax"
    (pkg / "qp").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "qp" / "__init__.py").write_text("def f():\n    from ..planner import plan\n")
    (pkg / "planner.py").write_text("from . import qp\n")
    known = {"vfi_jax", "vfi_jax.qp", "vfi_jax.planner"}
    assert _imports("vfi_jax.qp", pkg / "qp" / "__init__.py", known) == {"vfi_jax.planner"}
    assert _imports("vfi_jax.planner", pkg / "planner.py", known) == {"vfi_jax.qp"}


def test_every_package_is_installed():
    """pyproject.toml lists packages explicitly (``vfi_jax.configs`` is mapped from configs/): a new
    subpackage must be listed there, or a non-editable install would leave it out."""
    import tomllib

    listed = set(tomllib.loads((ROOT.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    packages = {_module_name(p) for p in ROOT.rglob("__init__.py")}
    assert packages - listed == set(), "add to [tool.setuptools] packages in pyproject.toml"

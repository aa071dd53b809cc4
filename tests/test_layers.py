"""The package tree is the layer diagram (docs/ARCHITECTURE.md, "Layers").

Every module of ``marsnav`` belongs to one layer; a module imports only its own layer or lower
ones, and no imports run in a circle, between packages or between the modules of one package.
Imports are read from each module's syntax tree, at the top and inside functions alike. A
function-level import is kept only for an optional heavy dependency (or a module of ours that
needs one at its top), in one function per dependency in a module (its guard); every other
import is at the top.
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "marsnav"

LAYERS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("rules", ("marsnav", "marsnav.env", "marsnav.rover_spec", "marsnav.resources", "marsnav._data"),
     "the assignment's rules, scenarios, observations, the single env; the rover's links; shipped data"),
    ("protocols", ("marsnav.interfaces",), "Policy, VelocityFilter, Controller, Plant, Command"),
    ("safety", ("marsnav.safety",), "barrier rows, the CBF-QP filter and its solvers, the pocket rule, the margin's math"),
    ("configuration", ("marsnav.system",), "SystemConfig, its sections, derived numbers, files, safety merge"),
    ("controllers", ("marsnav.controllers",), "the heading controller, nominal baselines"),
    ("loop", ("marsnav.loop",), "the decision of one cycle, kinematic plants, bookkeeping, the closed loop"),
    ("telemetry", ("marsnav.telemetry",), "the TXT log and its plots (the record of sim and deploy)"),
    ("world", ("marsnav.sdf",), "the SDF world: writer, reader, frames, geometry check"),
    ("physics", ("marsnav.sim",), "F2: MuJoCo and DART plants, DiffDrive, PosePublisher, video"),
    ("composition", ("marsnav.compose",), "the factory, plants of each fidelity, rollout, time limits, the envs, the F2 episode"),
    ("analysis", ("marsnav.analysis",), "the heading loop with python-control, F1's turning cost"),
    ("learning", ("marsnav.policy",), "training, imitation, export, loading, signing, evaluation"),
    ("evidence", ("marsnav.verification",), "campaigns, shards, store, oracle, statistics, tables, figures"),
    ("deployment", ("marsnav.deploy",), "the ROS nodes' logic, the graph orchestrator, parity"),
    ("tools", ("marsnav.benchmarks", "marsnav.report"), "benchmarks, the report"),
    ("commands", ("marsnav.cli", "marsnav.demo"), "marsnav.cli, every cli.py and *_cli.py, the demo"),
)
"""``(layer, packages or modules, what it holds)``, lowest first. Every ``cli.py`` and
``*_cli.py`` module is a command whatever its package (a command may import anything)."""

OPTIONAL = frozenset({
    "torch", "stable_baselines3", "gymnasium", "mujoco", "matplotlib", "ray", "cvxpy", "z3", "rclpy",
    "scipy", "control", "osqp", "imageio", "imageio_ffmpeg", "cryptography", "tensorboard", "tqdm", "PIL",
})
"""The optional heavy dependencies (extras ``train``, ``verify``, ``sim``, ``sign``, ``ros``):
the only imports that may wait inside a function."""



@dataclass(frozen=True)
class Import:
    source: str
    target: str
    line: int
    function: str | None
    """The function it is inside (None: at the top of the module)."""

    @property
    def top(self) -> bool:
        return self.function is None


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(name: str) -> list[Import]:
    """Every import statement's targets: ``from P import x`` names the module ``P.x`` when it is
    one, else ``P``."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    # at the top: not inside a function (a module-level ``if``/``try`` block counts as the top);
    # else the outermost function it is in
    function: dict[int, str] = {}
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                function.setdefault(id(node), f"{fn.name}:{fn.lineno}")
    found = []
    for node in ast.walk(tree):
        where = function.get(id(node))
        if isinstance(node, ast.Import):
            found += [Import(name, a.name, node.lineno, where) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            targets = {f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in MODULES else prefix for a in node.names}
            found += [Import(name, t, node.lineno, where) for t in sorted(targets)]
    return found


IMPORTS = {name: imports_of(name) for name in MODULES}


def internal(target: str) -> str | None:
    """The module of ours an import names (``marsnav.x.y`` of ``marsnav.x.y.Name``), or None."""
    while target and target not in MODULES:
        target = target.rpartition(".")[0]
    return target or None


def layer_of(name: str) -> int:
    if name.rpartition(".")[2] in ("cli", "__main__") or name.endswith("_cli"):
        return len(LAYERS) - 1
    best, index = "", None
    for i, (_, homes, _) in enumerate(LAYERS):
        for home in homes:
            if (name == home or name.startswith(home + ".")) and len(home) > len(best):
                best, index = home, i
    assert index is not None, f"{name} is in no layer: add it to LAYERS and docs/ARCHITECTURE.md"
    return index


def edges() -> dict[tuple[str, str], list[Import]]:
    found: dict[tuple[str, str], list[Import]] = defaultdict(list)
    for name, imports in IMPORTS.items():
        for imp in imports:
            target = internal(imp.target) if imp.target.split(".")[0] == "marsnav" else None
            if target is not None and target != name:
                found[(name, target)].append(imp)
    return found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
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


def diagram() -> str:
    """The layers, their modules, and the arrows between layers (with how many imports each)."""
    members: dict[int, list[str]] = defaultdict(list)
    for name in MODULES:
        members[layer_of(name)].append(name)
    arrows: dict[tuple[int, int], int] = defaultdict(int)
    for (a, b), imps in edges().items():
        if layer_of(a) != layer_of(b):
            arrows[(layer_of(a), layer_of(b))] += len(imps)
    lines = ["layers, lowest first (a module imports only its own layer or lower):"]
    for i, (layer, homes, what) in enumerate(LAYERS):
        lines.append(f"  {i:2d} {layer:<13} {', '.join(homes):<40} {len(members[i]):3d} modules  {what}")
    lines.append("arrows between layers (importer -> imported: import statements):")
    for i, (layer, _, _) in enumerate(LAYERS):
        down = [f"{LAYERS[j][0]} ({arrows[(i, j)]})" for j in range(len(LAYERS)) if (i, j) in arrows]
        if down:
            lines.append(f"  {layer:<13} -> {', '.join(down)}")
    return "\n".join(lines)


def test_every_module_is_importable_unless_an_optional_dependency_is_missing():
    skipped = []
    for name in MODULES:
        try:
            importlib.import_module(name)
        except ImportError as error:
            root = (error.name or "").split(".")[0]
            if root not in OPTIONAL and root != "_gl":
                raise
            skipped.append(f"{name} (needs {root})")
    if skipped:
        print("not imported, an optional dependency is missing:", ", ".join(skipped))


def test_no_import_runs_upward_or_in_a_circle(capsys: pytest.CaptureFixture[str]):
    graph: dict[str, set[str]] = defaultdict(set)
    upward = []
    for (a, b), imps in sorted(edges().items()):
        graph[a].add(b)
        if layer_of(b) > layer_of(a):
            for imp in imps:
                upward.append(f"  {a}:{imp.line} ({LAYERS[layer_of(a)][0]}) imports {b} ({LAYERS[layer_of(b)][0]})")
    circles = cycles(graph)
    text = diagram()
    with capsys.disabled():
        print("\n" + text + f"\n{len(upward)} upward imports, {len(circles)} circles")
    assert not upward, text + "\nupward imports:\n" + "\n".join(upward)
    assert not circles, text + "\nimports in a circle:\n" + "\n".join("  " + " <-> ".join(c) for c in circles)


def heavy_modules() -> dict[str, frozenset[str]]:
    """Each module of ours and the optional dependencies its top-level imports reach."""
    reach: dict[str, frozenset[str]] = {}

    def visit(name: str, seen: frozenset[str]) -> frozenset[str]:
        if name in reach:
            return reach[name]
        needs: set[str] = set()
        for imp in IMPORTS[name]:
            if not imp.top:
                continue
            root = imp.target.split(".")[0]
            if root in OPTIONAL:
                needs.add(root)
            elif root == "marsnav":
                target = internal(imp.target)
                if target is not None and target != name and target not in seen:
                    needs |= visit(target, seen | {name})
        reach[name] = frozenset(needs)
        return reach[name]

    for name in MODULES:
        visit(name, frozenset())
    return reach


def test_function_level_imports_are_only_optional_heavy_dependencies(capsys: pytest.CaptureFixture[str]):
    heavy = heavy_modules()
    light, repeated, kept = [], [], 0
    for name, imports in IMPORTS.items():
        guards: dict[str, set[str]] = defaultdict(set)  # dependency -> the functions importing it
        for imp in imports:
            if imp.top:
                continue
            root = imp.target.split(".")[0]
            if root in OPTIONAL:
                guards[root].add(imp.function or "")
            elif root == "marsnav" and heavy.get(internal(imp.target) or "", frozenset()):
                guards[internal(imp.target) or ""].add(imp.function or "")
            else:
                light.append(f"  {name}:{imp.line} imports {imp.target} inside a function")
            kept += 1
        for dependency, functions in guards.items():
            if len(functions) > 1:
                repeated.append(f"  {name} imports {dependency} in {len(functions)} functions: "
                                + ", ".join(sorted(functions)))
    with capsys.disabled():
        print(f"\n{kept} function-level imports: {kept - len(light)} of optional heavy dependencies, {len(light)} of light modules, "
              f"{len(repeated)} dependencies guarded in more than one function")
    assert not light, "move these to the top of their module:\n" + "\n".join(light)
    assert not repeated, "guard each optional dependency once per module:\n" + "\n".join(repeated)

"""The package's map of allowed dependencies (the rooms by role) and the rules of independence it keeps.

Each part of the package (a top-level module or a sub-package) may import only what ALLOWED names for it. The
rules read: the simulator (sim/) knows nothing of planning, training, the models or the datasets (it is a plant
and its controllers); planning works on objects and arrays, so it imports neither the datasets nor the trainer
nor the simulator; the models never import the datasets; only experiments/ and the command line compose
everything. The test reads every module's imports (at module level and inside functions) with `ast`.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import latentctl

PACKAGE = Path(latentctl.__file__).parent

#: Shared vocabulary every part may use: the core, robots, gravity and rate, the gait, x's layout, workspaces
FOUNDATION = {"latentctl", "_core", "constants", "fieldtypes", "robots", "collision", "io", "gait", "layout",
              "workspace", "cluster", "support_line"}

#: part -> the parts it may import (besides itself and FOUNDATION)
ALLOWED: dict[str, set[str]] = {
    **{name: set() for name in FOUNDATION},
    "data": set(),
    "models": set(),
    "judge": set(),
    "control": set(),                     # locomotion control (the MPC, the swing legs): simulator-free
    "sim": {"control"},
    "planning": {"models", "judge"},
    "runs": {"data", "models"},
    "export": {"models"},
    "training": {"data", "models", "runs", "planning", "judge"},   # oracle-in-the-loop rounds mine AM states
    "analysis": {"data", "models", "runs", "judge"},
    "timing": {"data", "models", "runs", "export"},
    "experiments": {"data", "models", "runs", "export", "planning", "judge", "sim", "training", "analysis", "timing",
                    "control"},
    "flags": set(),
    "cli": {"data", "models", "runs", "export", "planning", "judge", "sim", "training", "analysis", "timing",
            "experiments", "flags", "control"},
}

#: Pairs that must not import each other, in either direction (what the map above is for)
INDEPENDENT = [("sim", "planning"), ("sim", "training"), ("sim", "models"), ("sim", "data"), ("planning", "data"),
               ("models", "data")]
#: (a, b): a never imports b (b may use a): the trainer mines the planner's states; planners use the judge
NEVER = [("planning", "training"), ("judge", "planning"), ("judge", "models"), ("data", "models")]


def _part(module: str) -> str:
    """The part of a dotted module name: latentctl.planning.walk.plan -> planning, latentctl -> latentctl."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "latentctl"


def _modules() -> list[tuple[str, Path]]:
    out = []
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = list(f.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out.append((".".join(parts), f))
    return out


def _imports(source: str) -> set[str]:
    """Every latentctl module that `source` imports, at module level or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "latentctl":
            if node.module == "latentctl":  # `from latentctl import gait` imports a module, `... import Robot` not
                found |= {f"latentctl.{a.name}" for a in node.names if _part(f"latentctl.{a.name}") in ALLOWED}
                found.add("latentctl")
            else:
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "latentctl"}
    return found


def violations(modules: list[tuple[str, str]]) -> list[str]:
    """'module imports dep' for every import of (module name, source) pairs against ALLOWED."""
    out = []
    for module, source in modules:
        part = _part(module)
        for dep in sorted(_imports(source)):
            if _part(dep) not in ALLOWED[part] | FOUNDATION | {part}:
                out.append(f"{module} imports {dep} ({part} may import {sorted(ALLOWED[part]) or 'only the foundation'})")
    return out


def test_every_part_is_on_the_map():
    unplaced = sorted({_part(m) for m, _ in _modules()} - set(ALLOWED))
    assert not unplaced, f"parts of the package missing from ALLOWED: {unplaced}"


def test_the_map_keeps_its_independence_rules():
    for a, b in INDEPENDENT:
        assert b not in ALLOWED[a] and a not in ALLOWED[b], f"ALLOWED lets {a} and {b} depend on each other"
    for a, b in NEVER:
        assert b not in ALLOWED[a], f"ALLOWED lets {a} import {b}"


def test_no_module_imports_against_the_map():
    found = violations([(m, p.read_text()) for m, p in _modules()])
    assert not found, "imports against the dependency map:\n" + "\n".join(found)


@pytest.mark.parametrize("module, line", [
    ("latentctl.sim.controllers", "from latentctl.planning.walk.plan import WalkConfig"),   # the plant reads a plan
    ("latentctl.planning.stabilise", "from latentctl.data import Dataset"),                 # a planner opens data
    ("latentctl.models.latent", "from latentctl.data.dataset import Dataset"),
    ("latentctl.planning.walk.planner", "    from latentctl.training import train"),          # inside a function
    ("latentctl.judge.physics", "from latentctl import experiments"),
])
def test_a_wrong_import_is_caught(module, line):
    """The check fails on a deliberately wrong import added to a real module."""
    path = dict(_modules())[module]
    source = path.read_text()
    wrong = source + ("\n\ndef _f():\n" + line + "\n" if line.startswith(" ") else "\n" + line + "\n")
    assert not violations([(module, source)])
    found = violations([(module, wrong)])
    assert len(found) == 1 and found[0].startswith(f"{module} imports "), found


def _loaded_after_importing(package: str) -> list[str]:
    """The latentctl modules loaded in a fresh interpreter after importing `package` and all its modules."""
    code = f"""
import json, pkgutil, sys, importlib
pkg = importlib.import_module({package!r})
for info in pkgutil.walk_packages(pkg.__path__, {package!r} + "."):
    importlib.import_module(info.name)
print(json.dumps(sorted(m for m in sys.modules if m.startswith("latentctl"))))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("package, forbidden", [
    ("latentctl.planning", ("latentctl.training", "latentctl.data", "latentctl.sim", "latentctl.runs")),
    ("latentctl.sim", ("latentctl.planning", "latentctl.training", "latentctl.models", "latentctl.data")),
    ("latentctl.models", ("latentctl.data", "latentctl.training")),
])
def test_a_part_loads_nothing_it_must_not(package, forbidden):
    """Importing every module of a part in a fresh interpreter loads none of the parts it is independent of
    (what the ast check cannot see: imports through other modules)."""
    loaded = _loaded_after_importing(package)
    assert any(m.startswith(package + ".") for m in loaded)
    assert not [m for m in loaded if m.startswith(forbidden)], [m for m in loaded if m.startswith(forbidden)]


def test_no_function_is_over_80_lines():
    """Large functions hide their roles (issue 36): every function of the package fits in 80 lines."""
    long = []
    for module, path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 80:
                long.append(f"{module}.{node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert not long, "functions over 80 lines:\n" + "\n".join(long)


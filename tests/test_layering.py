"""The package's layers: each module imports only from its own layer or those below it.

Using a trained model needs neither the trainer (control/ and analysis/ never import training/) nor the
dataset package (models/ never imports data/); the stances are shared vocabulary in latentctl.gait.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import latentctl

PACKAGE = Path(latentctl.__file__).parent

#: Lowest first. A module may import from its own layer and every layer before it, nothing after.
LAYERS = [
    {"latentctl", "_core", "constants", "fieldtypes", "robots", "collision", "io", "gait", "cluster"},
    {"data"},
    {"models"},
    {"runs", "export"},
    {"control", "timing", "solver_compare"},
    {"training"},
    {"analysis"},
    {"sim"},
    {"ablations", "pipeline", "cli", "flags"},
]
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def _part(module: str) -> str:
    """The layer key of a dotted module name: latentctl.control.walk -> control, latentctl -> latentctl."""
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


def _imports(path: Path) -> set[str]:
    """Every latentctl module that `path` imports, at module level or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "latentctl":
            if node.module == "latentctl":  # `from latentctl import gait` imports a module, `... import Robot` not
                found |= {f"latentctl.{a.name}" for a in node.names if _part(f"latentctl.{a.name}") in RANK}
                found.add("latentctl")
            else:
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "latentctl"}
    return found


def test_every_module_has_a_layer():
    unplaced = sorted({_part(m) for m, _ in _modules()} - set(RANK))
    assert not unplaced, f"modules without a layer in LAYERS: {unplaced}"


def test_no_module_imports_a_higher_layer():
    violations = []
    for module, path in _modules():
        for dep in _imports(path):
            if RANK[_part(dep)] > RANK[_part(module)]:
                violations.append(f"{module} imports {dep}")
    assert not violations, "imports against the layers:\n" + "\n".join(violations)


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


def test_control_loads_nothing_from_training():
    loaded = _loaded_after_importing("latentctl.control")
    assert "latentctl.control.walk" in loaded and "latentctl.control.stabilise" in loaded
    assert not [m for m in loaded if m.startswith("latentctl.training")], loaded


def test_models_load_nothing_from_data_or_training():
    loaded = _loaded_after_importing("latentctl.models")
    assert "latentctl.models.checkpoint" in loaded
    assert not [m for m in loaded if m.startswith(("latentctl.data", "latentctl.training"))], loaded

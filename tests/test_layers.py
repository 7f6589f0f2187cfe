"""The package's structure: layers without cycles (import-linter and grimp), imports at module level,
and the old module paths kept as aliases (docs/architecture.md)."""

from __future__ import annotations

import ast
import importlib
import json
import subprocess
import sys
from pathlib import Path

import grimp
import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "vsform"

# Imports inside functions that are allowed: optional extras (imported only when used), and heavy
# modules kept off the start-up path on purpose. Each with its reason; anything else is a defect.
ALLOWED_INNER = {
    "numba": "optional extra [fast]",
    "mujoco": "optional extra [physics]",
    "zenoh": "optional extra [runtime]",
    "plotly": "optional extra [viewer]",
    "dask": "optional extra [cluster]",
    "distributed": "optional extra [cluster]",
    "pyarrow": "optional extra [sweep]",
    "imageio_ffmpeg": "optional extra [anim]",
    "imageio": "optional extra [anim]",
    "PIL": "optional extra [anim]",
    "xarray": "heavy (pandas): only when a result is saved or loaded",
    "matplotlib": "heavy: only when a figure is drawn",
    "rich": "only when progress is shown",
    "scipy": "heavy submodules (spatial, optimize) only where used",
    "sympy": "heavy: only when an expression is parsed",
    "playwright": "optional: browser tests only",
    "pandas": "heavy: only for to_dataframe",
    "optuna": "optional extra [tune]",
    "cryptography": "optional extra [runtime]",
    "cma": "optional extra [tune]",
    "qpsolvers": "optional extra [safety]",
}


def _graph() -> grimp.ImportGraph:
    return grimp.build_graph("vsform", include_external_packages=False, exclude_type_checking_imports=True)


def test_import_linter_contracts_hold() -> None:
    """The layers of pyproject.toml's [tool.importlinter] (base -> core -> ... -> cli): nothing imports upward."""
    exe = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run([str(exe), "--config", str(ROOT / "pyproject.toml"), "--no-cache"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_import_graph_has_no_cycle() -> None:
    """No cycle among vsform's modules at all (packages' __init__ re-exports included)."""
    g = _graph()
    G = nx.DiGraph()
    for m in g.modules:
        for i in g.find_modules_directly_imported_by(m):
            G.add_edge(m, i)
    cycles = [sorted(c) for c in nx.strongly_connected_components(G) if len(c) > 1]
    assert not cycles, cycles


def _inner_imports() -> list[tuple[str, int, str]]:
    out = []
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, ast.Import | ast.ImportFrom | ast.If):
                continue  # module level (an `if TYPE_CHECKING:` block included)
            for sub in ast.walk(node):
                if isinstance(sub, ast.Import):
                    out += [(str(path.relative_to(SRC)), sub.lineno, a.name) for a in sub.names]
                elif isinstance(sub, ast.ImportFrom):
                    out.append((str(path.relative_to(SRC)), sub.lineno, ("." * sub.level) + (sub.module or "")))
    return out


def test_no_imports_inside_functions_except_extras() -> None:
    """Function-level imports only of optional extras and of heavy modules, each named with its reason
    in ALLOWED_INNER; never of a vsform module (a cycle dodged is a layering defect)."""
    bad = [(f, n, m) for f, n, m in _inner_imports() if m.split(".")[0] not in ALLOWED_INNER]
    assert not bad, "\n".join(f"{f}:{n}: import {m}" for f, n, m in bad)


def test_no_any_for_a_scenario() -> None:
    """Signatures name the scenario's type: no ``sc: Any``/``scenario: Any`` and no attribute probes on it."""
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if any(s in line for s in ("sc: Any", "scenario: Any", "getattr(sc,", "getattr(scenario,")):
                bad.append(f"{path.relative_to(SRC)}:{k}: {line.strip()}")
    assert not bad, "\n".join(bad)


LEGACY = json.loads((ROOT / "tests" / "data" / "legacy_names.json").read_text())


@pytest.mark.parametrize("module", sorted(LEGACY))
def test_old_module_paths_still_resolve(module: str) -> None:
    """Every public name of the 0.1 modules (recorded from the pre-redesign tree) is still importable
    from its old path, for one release."""
    mod = importlib.import_module(module)
    missing = [n for n in LEGACY[module] if not hasattr(mod, n)]
    assert not missing, f"{module}: {missing}"


def test_old_system_constructor_builds_the_same_system() -> None:
    from vsform.system import System  # the old path

    import vsform
    from vsform.build import build_system

    sc = vsform.paper.section4("dynamic", "connected")
    a, b = System.from_scenario(sc), build_system(sc)
    assert (a.initial_state == b.initial_state).all() and (a.matrices.C_x != b.matrices.C_x).nnz == 0

"""Import structure: the core imports none of its front ends, nor the libraries only they need.

Each case imports its modules in a fresh interpreter (outside the checkout) and looks at
`sys.modules`; importing is monotonic, so a forbidden module loaded by any of them is found.
The core's own sources are also read for imports inside functions, which only run later."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import beatguard
import pytest

pytestmark = pytest.mark.integration  # imports in fresh interpreters

CORE = [
    "beatguard",
    "beatguard.detector",
    "beatguard.model",
    "beatguard.loading",
    "beatguard.approval",
    "beatguard.planning",
    "beatguard.timing",
]
FRONT_ENDS = ["beatguard.service", "beatguard.bench", "beatguard.viz", "beatguard.importer"]
IMPORT_EXTRA = ["trimesh", "yourdfpy"]  # the optional `import` extra: only beatguard.importer needs them
# The one lazy import of a front end the core may make: a cell whose robot is a URDF imports it
# on load (the import extra); loading any other cell loads no importer (test_urdf_cells.py).
LAZY = {"loading.py": ["beatguard.importer.cache"]}
SERVICE = ["beatguard.service.server", "beatguard.service.cli", "beatguard.service.handlers", "beatguard.service.client"]

CASES = {
    "core": (CORE, [*FRONT_ENDS, "zenoh", "matplotlib", *IMPORT_EXTRA]),
    "schema": (["beatguard.service.schema"], ["ruckig", "ompl", "zenoh", "matplotlib"]),
    "service": (SERVICE, ["beatguard.viz", "matplotlib", "beatguard.importer", *IMPORT_EXTRA]),  # optional extras
}

LOADED = """
import importlib, json, sys
for name in sys.argv[1:]:
    importlib.import_module(name)
print(json.dumps(sorted(sys.modules)))
"""


def under(name: str, prefixes: list[str]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


@pytest.mark.parametrize("case", list(CASES))
def test_modules_do_not_load_what_they_must_not(tmp_path, case):
    modules, forbidden = CASES[case]
    run = subprocess.run([sys.executable, "-c", LOADED, *modules], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    loaded = json.loads(run.stdout.splitlines()[-1])
    assert set(modules) <= set(loaded)
    assert [m for m in loaded if under(m, forbidden)] == [], f"importing {modules} loads forbidden modules"


def imports_of(path: Path) -> set[str]:
    """Absolute module names imported anywhere in a file (also inside functions); relative
    imports of the core resolved against `beatguard`."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = "beatguard" + (f".{base}" if base else "")
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def test_core_sources_import_no_front_end_even_lazily():
    core = Path(beatguard.__file__).parent
    files = sorted(core.rglob("*.py"))  # the compiled core (`_core/`) too
    assert len(files) >= len(CORE) and core / "_core" / "detection.py" in files
    found = {
        f.name: sorted(
            n for n in imports_of(f) if under(n, [*FRONT_ENDS, "zenoh", "matplotlib"]) and not under(n, LAZY.get(f.name, []))
        )
        for f in files
    }
    assert {name: hits for name, hits in found.items() if hits} == {}


def test_the_source_check_sees_a_lazy_front_end_import(tmp_path):
    path = tmp_path / "lazy.py"
    path.write_text("def f():\n    from .service import cli\n    import zenoh\n")
    assert {"beatguard.service.cli", "zenoh"} <= imports_of(path)


PUBLIC = """
import json, sys
import beatguard
before = sorted(m for m in sys.modules if m.split(".")[0] in ("ompl", "ruckig"))
from beatguard import approve_path, plan, PlanStatus
print(json.dumps([before, plan.__module__, approve_path.__module__, PlanStatus.__module__,
                  "ompl" in sys.modules, sorted(set(beatguard.__all__) - set(dir(beatguard)))]))
"""


def test_import_beatguard_loads_no_ompl_and_plan_and_approve_resolve_on_use(tmp_path):
    run = subprocess.run([sys.executable, "-c", PUBLIC], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    before, plan_module, approve_module, status_module, ompl_after, missing = json.loads(run.stdout.splitlines()[-1])
    assert before == []  # neither OMPL nor ruckig at `import beatguard`
    assert (plan_module, approve_module, status_module) == ("beatguard.planning", "beatguard.approval", "beatguard.planning")
    assert ompl_after and missing == []  # the first use imported planning; every public name is listed by dir()


@pytest.mark.parametrize("name", ["kernels", "batch_kernels", "packed", "kernel_cache", "layout", "geometry", "detection"])
def test_the_compiled_core_is_not_in_the_public_namespace(name):
    assert name not in beatguard.__all__ and name not in dir(beatguard)
    with pytest.raises(AttributeError):
        getattr(beatguard, name)

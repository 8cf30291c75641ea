"""Packaging: one import package, `beatguard`, with its data; the tests import the installed
package, never a second copy from the working directory."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import beatguard
import beatguard.bench
import beatguard.robots
import beatguard.service
import beatguard.viz  # noqa: F401  (all five compared with a fresh interpreter's)
import pytest

pytestmark = pytest.mark.integration  # builds and installs the wheel

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {
    "planner": "beatguard",
    "service": "beatguard/service",
    "robots": "beatguard/robots",
    "bench": "beatguard/bench",
    "viz": "beatguard/viz",
    "importer": "beatguard/importer",
}
TOP_LEVEL = sorted(FOLDERS)  # the folder names, which are no import names
SKIP = shutil.ignore_patterns(".*", "__pycache__", "*.egg-info", "build", "dist")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    """The wheel built from a copy of the checkout (the build leaves nothing in the checkout)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=SKIP)
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp / "dist"), str(src)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    (path,) = (tmp / "dist").glob("beatguard-*.whl")
    with zipfile.ZipFile(path) as whl:
        yield whl


def dist_info(whl: zipfile.ZipFile) -> str:
    (name,) = {n.split("/", 1)[0] for n in whl.namelist() if n.split("/", 1)[0].endswith(".dist-info")}
    return name


def test_wheel_holds_one_package_beatguard(wheel):
    info = dist_info(wheel)
    assert wheel.read(f"{info}/top_level.txt").decode().split() == ["beatguard"]
    outside = [n for n in wheel.namelist() if not n.startswith(("beatguard/", f"{info}/"))]
    assert outside == []


def test_wheel_holds_every_module_and_data_file(wheel):
    names = set(wheel.namelist())
    expected = {
        f"{FOLDERS[folder]}/{path.relative_to(ROOT / folder)}"
        for folder in FOLDERS
        for path in (ROOT / folder).rglob("*")
        if path.suffix in (".py", ".toml", ".json")
    }
    assert {n for n in expected if n.endswith(".toml")} >= {"beatguard/robots/ur5.toml", "beatguard/robots/cells/dual-ur5.toml"}
    assert "beatguard/bench/problems.json" in expected
    assert sorted(expected - names) == []
    assert not any("/tests/" in n or n.startswith("tests/") for n in names)


WHEEL_ALONE = """
import json, sys
import beatguard, beatguard.robots
from beatguard import load_cell
from importlib import resources
cells = beatguard.robots.cell_ids()
planning = beatguard.robots.planning_cell_ids()
problems = json.loads((resources.files("beatguard.bench") / "problems.json").read_text())
print(json.dumps({"file": beatguard.__file__, "cells": cells, "joints": [load_cell(c).n_joints for c in cells],
                  "planning": planning,
                  "problem_cells": sorted(problems["cells"])}))
"""


def test_the_wheel_alone_serves_the_built_in_cells(wheel, tmp_path):
    site = tmp_path / "site"
    wheel.extractall(site)
    run = subprocess.run(
        [sys.executable, "-c", WHEEL_ALONE],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(site)},
    )
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.splitlines()[-1])
    assert Path(out["file"]).is_relative_to(site)  # imported from the wheel's files, not the checkout
    assert sorted(out["cells"]) == ["dual-ur5", "dual-ur5-paper", "sr10c", "sr5a", "zu3-g10", "zu3-g10-paper"], out
    joints = {"dual-ur5": 12, "dual-ur5-paper": 12, "sr10c": 6, "sr5a": 6, "zu3-g10": 10, "zu3-g10-paper": 10}
    assert dict(zip(out["cells"], out["joints"])) == joints, out
    # The planning suites cover every cell but the paper-reproduction cells (robots.planning_cell_ids).
    assert out["planning"] == ["dual-ur5", "sr10c", "sr5a", "zu3-g10"], out
    assert out["problem_cells"] == out["planning"]


# --------------------------------------------------------------------------- the installed package

FRESH = """
import importlib.util, json, sys
import beatguard, beatguard.service, beatguard.robots, beatguard.bench, beatguard.viz, beatguard.importer
found = {name: importlib.util.find_spec(name) is not None for name in sys.argv[1:]}
files = {m: sys.modules[m].__file__ for m in ("beatguard", "beatguard.service", "beatguard.robots", "beatguard.bench",
                                              "beatguard.viz", "beatguard.importer")}
print(json.dumps({"found": found, "files": files}))
"""


def fresh(tmp_path) -> dict:
    """A fresh interpreter started outside the checkout: where the installed package lives."""
    run = subprocess.run([sys.executable, "-c", FRESH, *TOP_LEVEL], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.splitlines()[-1])


def test_tests_import_the_installed_package(tmp_path):
    installed = fresh(tmp_path)["files"]
    assert {name: sys.modules[name].__file__ for name in installed} == installed
    direct = json.loads(metadata.distribution("beatguard").read_text("direct_url.json") or "{}")
    if direct.get("dir_info", {}).get("editable"):  # the editable mapping points into this checkout
        assert direct["url"] == ROOT.as_uri()
        for name, folder in (
            ("beatguard", "planner"),
            ("beatguard.service", "service"),
            ("beatguard.robots", "robots"),
            ("beatguard.bench", "bench"),
            ("beatguard.viz", "viz"),
        ):
            assert Path(installed[name]) == ROOT / folder / "__init__.py", (name, installed[name])
    # No module of this process is a second copy: every beatguard module is a file of the package,
    # and no folder of the checkout is imported under its own name.
    package_dirs = [Path(installed[name]).parent for name in installed]
    for name, module in list(sys.modules.items()):
        if name == "beatguard" or name.startswith("beatguard."):
            file = getattr(module, "__file__", None)
            assert file is None or any(Path(file).is_relative_to(d) for d in package_dirs), (name, file)
    assert [name for name in TOP_LEVEL if name in sys.modules] == []


def test_folder_names_are_not_importable_outside_the_checkout(tmp_path):
    assert fresh(tmp_path)["found"] == dict.fromkeys(TOP_LEVEL, False)

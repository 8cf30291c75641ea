"""Compiled kernels are never stale: their cache is keyed by every kernel source, and a first
run says once, on stderr, that it compiles them."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import beatguard
import beatguard.robots
import pytest
from beatguard._core import kernel_cache
from beatguard._core.kernel_cache import kernel_sources, source_key

PACKAGE = Path(beatguard.__file__).parent
CORE = PACKAGE / "_core"


@pytest.fixture
def package_copy(tmp_path):
    """The compiled core's modules, and package modules that compile nothing, copied to a folder of their own."""
    copy = tmp_path / "core"
    copy.mkdir()
    for path in [*CORE.glob("*.py"), PACKAGE / "planning.py", PACKAGE / "approval.py", PACKAGE / "transforms.py"]:
        shutil.copy(path, copy / path.name)
    return copy


def test_kernel_sources_are_the_kernel_modules_and_what_they_import(package_copy):
    names = [p.name for p in kernel_sources(package_copy)]
    assert {"detection.py", "certificate.py", "geometry.py", "layout.py"} <= set(names)
    assert "planning.py" not in names and "approval.py" not in names  # no kernels, not imported by kernels
    # a new kernel module counts without an edit anywhere, and so do the modules it imports
    (package_copy / "batch_kernels.py").write_text(
        "from numba import njit\n\nfrom .transforms import rpy_to_rotation\n\n\n"
        "@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    )
    names = [p.name for p in kernel_sources(package_copy)]
    assert "batch_kernels.py" in names and "transforms.py" in names


@pytest.mark.parametrize("name", ["geometry.py", "detection.py", "certificate.py", "layout.py"])
def test_key_changes_when_a_kernel_source_changes(package_copy, name):
    before = source_key(kernel_sources(package_copy))
    path = package_copy / name
    path.write_text(path.read_text() + "\n# a change\n")
    after = source_key(kernel_sources(package_copy))
    assert after != before
    assert source_key(kernel_sources(package_copy)) == after  # the key is a function of the sources


def test_key_ignores_modules_the_kernels_do_not_use(package_copy):
    before = source_key(kernel_sources(package_copy))
    path = package_copy / "planning.py"
    path.write_text(path.read_text() + "\n# a change\n")
    assert source_key(kernel_sources(package_copy)) == before


def test_beatguard_kernels_are_cached_under_the_key_and_nobody_elses_code_moves(tmp_path):
    from beatguard._core import detection

    directory = kernel_cache.cache_directory()
    assert directory.name.endswith(kernel_cache.kernel_key())
    assert Path(detection.check_kernel._cache.cache_path) == directory
    module = tmp_path / "someone_else.py"
    module.write_text("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 1\n")
    sys.path.insert(0, str(tmp_path))
    try:
        import someone_else
    finally:
        sys.path.remove(str(tmp_path))
    assert Path(someone_else.f._cache.cache_path) != directory  # numba's own locators decide for other code


def test_without_numbas_locator_api_kernels_are_cached_in_the_keyed_directory_alike(monkeypatch):
    """The fallback of `register` (the locator probe made to fail): numba's public cache setting
    points into the same keyed directory, and a kernel compiled there gives the same result and
    leaves its index where `index_exists` finds it."""
    from numba import njit
    from numba.core import caching, config

    directory = kernel_cache.cache_directory()
    fast = njit(cache=True)(kernel_cache._probe_function)
    assert kernel_cache.keyed_by_locator and Path(fast.stats.cache_path) == directory
    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)
    monkeypatch.setattr(caching.CacheImpl, "_locator_classes", list(caching.CacheImpl._locator_classes))
    monkeypatch.setattr(kernel_cache, "keyed_by_locator", True)
    monkeypatch.setattr(kernel_cache, "_locator_serves", lambda: False)
    assert kernel_cache.register() is False and not kernel_cache.keyed_by_locator
    assert kernel_cache.KernelCacheLocator not in caching.CacheImpl._locator_classes
    slow = njit(cache=True)(kernel_cache._probe_function)
    assert Path(slow.stats.cache_path).is_relative_to(directory) and Path(slow.stats.cache_path) != directory
    assert slow(41) == fast(41) == 42
    assert kernel_cache.index_exists(slow)


def test_index_lookup_without_numbas_index_path_finds_the_same_indexes(monkeypatch):
    """The fallback of `index_exists` (the index-path probe made to fail): numba's index files
    looked for by name give the same answer for every kernel (compiled or not yet)."""
    dispatchers = kernel_cache._kernel_dispatchers()
    fast = [kernel_cache.index_exists(d) for d in dispatchers]
    assert any(fast) and all(kernel_cache._index_path(d) for d in dispatchers)
    cached = kernel_cache.kernels_cached()
    monkeypatch.setattr(kernel_cache, "_index_path", lambda dispatcher: None)
    assert [kernel_cache.index_exists(d) for d in dispatchers] == fast
    assert kernel_cache.kernels_cached() == cached


def _run(code: str, env: dict, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True, timeout=600)


def _environment(cache: Path, pythonpath: Path | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["NUMBA_CACHE_DIR"] = str(cache)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    return env


@pytest.mark.integration
def test_an_unwritable_numba_cache_dir_falls_back_to_a_keyed_directory(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    code = "from beatguard._core import kernel_cache as k; print(k.cache_directory()); print(k.kernel_key())"
    done = _run(code, _environment(blocker / "numba"), tmp_path)
    assert done.returncode == 0, done.stderr
    directory, key = done.stdout.split()
    assert not directory.startswith(str(blocker)) and Path(directory).name.startswith(f"kernels-{key}")


ANNOUNCE = """
import beatguard
from beatguard._core.kernel_cache import announce_compile, kernels_cached
from beatguard.planning import warm_up
compiling = announce_compile()
announce_compile()  # once per process
cell = beatguard.load_cell("sr5a")
beatguard.check(cell, cell.home)
complete = kernels_cached()  # the first check leaves every kernel cached
warm_up(cell)
print(compiling, complete)
"""


@pytest.fixture(scope="module")
def compiled_cache(tmp_path_factory):
    """A NUMBA_CACHE_DIR filled by a first run; the runs' outputs."""
    cache = tmp_path_factory.mktemp("numba-cache")
    env = _environment(cache)
    first = _run(ANNOUNCE, env, cache)
    second = _run(ANNOUNCE, env, cache)
    return cache, first, second


@pytest.mark.integration
def test_first_run_announces_compiling_once_and_a_cached_run_says_nothing(compiled_cache):
    cache, first, second = compiled_cache
    assert first.returncode == 0, first.stderr
    assert first.stdout.strip() == "True True"
    assert first.stderr.count("compiling the collision kernels") == 1, first.stderr
    assert [p.name for p in cache.iterdir()] == [f"beatguard-kernels-{kernel_cache.kernel_key()}"]
    assert second.returncode == 0, second.stderr
    assert second.stdout.strip() == "False True"
    assert "compiling" not in second.stderr, second.stderr


PROBE = """
import numpy as np, beatguard
from beatguard._core import detection
from beatguard._core.layout import MODE_ALL, ROW_LENGTH, SPHERE_WIDTH
assert beatguard.__file__.startswith({site!r}), beatguard.__file__
cell = beatguard.load_cell("sr5a")
a = cell.arrays
n = len(a.pairs)
frames, world = a.fixed_frames.copy(), np.zeros((len(a.shape_i), ROW_LENGTH))
spheres = np.zeros((len(a.shape_i), SPHERE_WIDTH))
hits, relations = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
detection.report_kernel(cell.home, a.joint_i, a.joint_f, a.shape_i, a.shape_f, a.pairs, frames, world, spheres,
                      np.zeros(n), MODE_ALL, np.concatenate([[1e6], np.zeros(n)]), hits, relations, np.zeros(n))
print(int((relations == int(beatguard.Relation.POINT)).sum()))
"""


@pytest.mark.integration
def test_a_changed_kernel_source_is_compiled_again_not_loaded_stale(tmp_path, compiled_cache):
    """End to end, with the cache of a first run: a copy of the package with one constant of
    geometry.py changed (detection.py inlines geometry.py) shows the changed behaviour at once."""
    cache, first, _ = compiled_cache
    assert first.returncode == 0, first.stderr
    site = tmp_path / "site"
    package = site / "beatguard"
    shutil.copytree(PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__"))
    robots = Path(beatguard.robots.__file__).parent
    shutil.copytree(robots, package / "robots", ignore=shutil.ignore_patterns("__pycache__"), dirs_exist_ok=True)
    env = _environment(cache, site)
    probe = PROBE.format(site=str(site))
    before = _run(probe, env, tmp_path)
    assert before.returncode == 0, before.stderr
    geometry = package / "_core" / "geometry.py"
    text = geometry.read_text()
    assert text.count("LENGTH_TOLERANCE = 1e-9") == 1
    # relation() calls every capsule axis a POINT when the length tolerance exceeds every link
    geometry.write_text(text.replace("LENGTH_TOLERANCE = 1e-9", "LENGTH_TOLERANCE = 1e3"))
    after = _run(probe, env, tmp_path)
    assert after.returncode == 0, after.stderr
    assert int(after.stdout) > int(before.stdout), (before.stdout, after.stdout)

"""Where numba caches beatguard's compiled kernels, keyed by the kernels' source.

numba's own cache notices a change to a function's own file only, while beatguard's kernels
inline code from other modules (`detection.py` inlines `geometry.py`, both read `layout.py`'s
constants). So beatguard's kernels are cached in a directory named after a hash of every
kernel source: the package modules that define numba kernels (found by their decorators, so a
new kernel module counts without an edit here) and the package modules they import. Any
change to any of them gives a new directory, and the code compiled for other sources is never
loaded.

The directory is `beatguard-kernels-<key>` under NUMBA_CACHE_DIR when that is set, else
`kernels-<key>` under the package's `__pycache__`, else (not writable) under the user's cache
directory (see `cache_directory`). Only functions defined in this package's own folder are placed there: numba caches
everybody else's code where it always does. Importing this module installs the locator
(`register()`); the package's `__init__` imports it before any kernel module.

A cache locator is numba's private API (`caching._CacheLocator`, `CacheImpl._locator_classes`),
and so is a dispatcher's index path: each is checked once against numba's public
`Dispatcher.stats.cache_path` (`register`, `_index_path`), with a fallback through public
settings (NUMBA_CACHE_DIR set to the keyed directory for this process; numba's `.nbi` index
files looked for by name).

`announce_compile()` tells a user once, on stderr, that the kernels are being compiled.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib
import importlib.util
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path

from numba.core import caching, config
from numba.misc.appdirs import AppDirs

PACKAGE_DIR = Path(__file__).resolve().parent
COMPILE_SECONDS = "about 25 s"  # a first compile of every kernel on a 2-core machine: 20-25 s

_KERNEL_DECORATOR = re.compile(rb"^\s*@(?:numba\.)?(?:njit|jit|vectorize|guvectorize|cfunc|stencil)\b", re.M)


def kernel_sources(package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """The package's modules that define numba kernels, and the package modules they import
    (transitively): every file whose change can change compiled code. Sorted by name."""
    modules = {p.stem: p for p in Path(package_dir).glob("*.py")}
    wanted = [name for name, path in modules.items() if _KERNEL_DECORATOR.search(path.read_bytes())]
    found = set()
    while wanted:
        name = wanted.pop()
        if name in found:
            continue
        found.add(name)
        wanted.extend(n for n in _package_imports(modules[name]) if n in modules)
    return sorted((modules[n] for n in found), key=lambda p: p.name)


_RELATIVE_IMPORT = re.compile(rb"^[ \t]*from \.(\w*) import[ \t]*(\([^)]*\)|[^\n]*)", re.M)


def _package_imports(path: Path) -> set[str]:
    """Names of the sibling modules `path` imports relatively (`from .x import`, `from . import x`)."""
    names = set()
    for module, imported in _RELATIVE_IMPORT.findall(path.read_bytes()):
        if module:
            names.add(module.decode())
        else:
            text = imported.decode().split("#")[0].strip("()")
            names.update(n.split()[0] for n in text.replace("\n", ",").split(",") if n.strip())
    return names


def source_key(files: Iterable[Path]) -> str:
    """Hash (hex, 16 digits) of the files' names and contents, in a fixed order."""
    h = hashlib.sha256()
    for path in sorted(Path(f) for f in files):
        h.update(path.name.encode() + b"\0")
        data = path.read_bytes()
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:16]


# Kernel modules of the front ends, outside this folder (they import no package module
# relatively): kernel sources too, served by the locator, compiled on their first use.
FRONT_END_KERNELS = ("beatguard.service.qfile_kernels",)


@lru_cache(maxsize=1)
def _front_end_kernel_files() -> tuple[Path, ...]:
    """The files of FRONT_END_KERNELS, found without importing their packages (the core never
    imports a front end): the package's folder from its spec, the module's file in it."""
    files = []
    for name in FRONT_END_KERNELS:
        package, _, module = name.rpartition(".")
        try:
            spec = importlib.util.find_spec(package)  # imports `beatguard` only, not the package
        except ModuleNotFoundError:  # a copy of the core without its front ends
            spec = None
        for folder in (spec.submodule_search_locations or []) if spec is not None else []:
            path = Path(folder) / f"{module}.py"
            if path.is_file():
                files.append(path.resolve())
                break
    return tuple(files)


@lru_cache(maxsize=1)
def _package_kernel_sources() -> tuple[Path, ...]:
    return tuple(kernel_sources()) + _front_end_kernel_files()


@lru_cache(maxsize=1)
def kernel_key() -> str:
    """`source_key` of this package's kernel sources."""
    return source_key(_package_kernel_sources())


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


@lru_cache(maxsize=1)
def cache_directory() -> Path:
    """The directory of beatguard's compiled kernels for the current sources (created).

    NUMBA_CACHE_DIR when set, else the package's `__pycache__`, else the user's cache
    directory; when none is writable, a temporary directory removed at exit (the kernels are
    then compiled by every process, but never loaded stale from numba's own locations).
    """
    key = kernel_key()
    candidates = []
    if config.CACHE_DIR:
        candidates.append(Path(config.CACHE_DIR) / f"beatguard-kernels-{key}")
    candidates.append(PACKAGE_DIR / "__pycache__" / f"kernels-{key}")
    candidates.append(Path(AppDirs(appname="beatguard", appauthor=False).user_cache_dir) / f"kernels-{key}")
    for path in candidates:
        if _writable(path):
            return path
    path = Path(tempfile.mkdtemp(prefix=f"beatguard-kernels-{key}-"))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


class KernelCacheLocator(getattr(caching, "_CacheLocator", object)):
    """numba cache locator for functions defined in this package's folder: the
    `cache_directory()`, with the kernel-source key as the freshness stamp."""

    def __init__(self, py_func, py_file: str, path: Path) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._path = str(path)

    def get_cache_path(self) -> str:
        return self._path

    def get_source_stamp(self) -> str:
        return kernel_key()

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file: str):
        path = Path(py_file).resolve()
        if path.parent != PACKAGE_DIR and path not in _front_end_kernel_files():
            return None  # not beatguard's: numba's own locators decide
        return cls(py_func, py_file, cache_directory())


def _probe_function(x):  # a function of this folder that is never compiled: `_locator_serves`
    return x + 1


def _locator_serves() -> bool:
    """Whether numba places this folder's functions where `KernelCacheLocator` says: checked on
    `_probe_function` through the public `Dispatcher.stats.cache_path` (nothing is compiled)."""
    from numba import njit

    try:
        return Path(njit(cache=True)(_probe_function).stats.cache_path) == cache_directory()
    except Exception:  # numba's locator API changed under the locator: the fallback
        return False


keyed_by_locator = False  # True once `register` found the locator serving; False: the fallback


def register() -> bool:
    """Put `KernelCacheLocator` first in numba's locator list (once) when numba takes it (the
    probe `_locator_serves`); otherwise remove it again and set numba's public cache directory
    setting (NUMBA_CACHE_DIR, `numba.config.CACHE_DIR`), for this process, to the keyed
    `cache_directory()`: the kernels of other sources are then never loaded either (another key,
    another directory), but every other numba function of this process is cached there too.
    Returns True for the locator, False for the fallback."""
    global keyed_by_locator
    locators = getattr(getattr(caching, "CacheImpl", None), "_locator_classes", None)
    if isinstance(locators, list):
        if KernelCacheLocator not in locators:
            locators.insert(0, KernelCacheLocator)
        if _locator_serves():
            keyed_by_locator = True
            return True
        locators.remove(KernelCacheLocator)
    config.CACHE_DIR = str(cache_directory())
    keyed_by_locator = False
    return False


def _kernel_dispatchers() -> list:
    """The kernels Python calls: public, not-inlined dispatchers of the kernel modules."""
    from numba.core.registry import CPUDispatcher

    out = []
    for path in _package_kernel_sources():
        if path.parent != PACKAGE_DIR:
            continue  # a front end's, compiled on its first use
        if not _KERNEL_DECORATOR.search(path.read_bytes()):
            continue  # a module the kernels import, with no kernels of its own
        module = importlib.import_module(f"{__package__}.{path.stem}")
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and not name.startswith("_") and value.__module__ == module.__name__:
                if value.targetoptions.get("inline", "never") != "always":
                    out.append(value)
    return out


def _index_path(dispatcher) -> str | None:
    """numba's private path of the dispatcher's cache index, when it is a `.nbi` file in the
    dispatcher's public `stats.cache_path` (the check); None otherwise."""
    cache = getattr(dispatcher, "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    try:
        folder = Path(dispatcher.stats.cache_path)
    except AttributeError:
        return None
    if not isinstance(index, str) or not index.endswith(".nbi") or Path(index).parent != folder:
        return None
    return index


def index_exists(dispatcher) -> bool:
    """Whether the dispatcher has a cache index: at `_index_path`, or (the fallback) a numba index
    file (`*.nbi`) named after the function and its line in its `stats.cache_path`."""
    index = _index_path(dispatcher)
    if index is not None:
        return os.path.exists(index)
    func = dispatcher.py_func
    pattern = f"*{func.__qualname__}-{func.__code__.co_firstlineno}.py*.nbi"
    return any(Path(dispatcher.stats.cache_path).glob(pattern))


def kernels_cached() -> bool:
    """True when every kernel Python calls has a cache index for the current sources."""
    return all(index_exists(dispatcher) for dispatcher in _kernel_dispatchers())


_announced = False


def announce_compile(stream=None) -> bool:
    """Say once per process, on `stream` (stderr), that the kernels are being compiled and how
    long that takes, when they are not cached for the current sources; say nothing when they
    are. Returns True when they are about to be compiled. Call it before the first check."""
    global _announced
    if kernels_cached():
        return False
    if not _announced:
        _announced = True
        where = cache_directory()
        print(
            f"beatguard: compiling the collision kernels ({COMPILE_SECONDS}, once; cached in {where})",
            file=stream if stream is not None else sys.stderr,
            flush=True,
        )
    return True


register()

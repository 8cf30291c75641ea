"""Where numba caches beatguard's compiled kernels, keyed by the kernels' source.

numba's own cache notices a change to a function's own file only, while beatguard's kernels
inline code from other modules (`kernels.py` inlines `geometry.py`, both read `layout.py`'s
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

`announce_compile()` tells a user once, on stderr, that the kernels are being compiled.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib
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


@lru_cache(maxsize=1)
def _package_kernel_sources() -> tuple[Path, ...]:
    return tuple(kernel_sources())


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


class KernelCacheLocator(caching._CacheLocator):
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
        if Path(py_file).resolve().parent != PACKAGE_DIR:
            return None  # not beatguard's: numba's own locators decide
        return cls(py_func, py_file, cache_directory())


def register() -> None:
    """Put `KernelCacheLocator` first in numba's locator list (once)."""
    locators = caching.CacheImpl._locator_classes
    if KernelCacheLocator not in locators:
        locators.insert(0, KernelCacheLocator)


def _kernel_dispatchers() -> list:
    """The kernels Python calls: public, not-inlined dispatchers of the kernel modules."""
    from numba.core.registry import CPUDispatcher

    out = []
    for path in _package_kernel_sources():
        if not _KERNEL_DECORATOR.search(path.read_bytes()):
            continue  # a module the kernels import, with no kernels of its own
        module = importlib.import_module(f"{__package__}.{path.stem}")
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and not name.startswith("_") and value.__module__ == module.__name__:
                if value.targetoptions.get("inline", "never") != "always":
                    out.append(value)
    return out


def kernels_cached() -> bool:
    """True when every kernel Python calls has a cache index for the current sources."""
    for dispatcher in _kernel_dispatchers():
        cache = getattr(dispatcher, "_cache", None)
        index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
        if index is None or not os.path.exists(index):
            return False
    return True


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
        print(f"beatguard: compiling the collision kernels ({COMPILE_SECONDS}, once; cached in {where})",
              file=stream if stream is not None else sys.stderr, flush=True)  # fmt: skip
    return True


register()

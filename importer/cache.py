"""Robot files imported from URDFs when a cell is loaded, cached by digest.

A cell's `[[robots]] model` may be a URDF or xacro file (docs/ROBOT_FORMAT.md):
`imported_robot` gives the robot file `beatguard import urdf` writes for it, from the cache
when a verified entry exists, else imported by `import_urdf` and stored.

The key is the SHA-256 of everything the robot file is made from: the URDF (as xacro expands
it) and its resolved path, the SRDF, the content of every collision mesh, the options
(package folders and names, shapes per link, flange), and the importer: the sources of
`beatguard.importer` and the versions of the libraries it fits with. An entry is
`<key>.toml`; its first line records the key and the SHA-256 of the rest of the file. An
entry whose first line does not match (corrupted, truncated, edited by hand, or made for
other inputs) is never used: the URDF is imported again and the entry replaced, written to a
temporary file and renamed, so a reader never sees a partial entry.

The folder is `$BEATGUARD_CACHE_DIR/urdf` when that is set, else `urdf` in the user's cache
folder (`$XDG_CACHE_HOME/beatguard/urdf`, by default `~/.cache/beatguard/urdf` on Linux).
When it cannot be written, every load imports the URDF again (nothing is stored).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from beatguard.errors import BadInput

FORMAT = "beatguard-urdf-cache 1"
LIBRARIES = ("yourdfpy", "trimesh", "scipy", "numpy", "xacro")  # their versions are part of the key
_HEADER = "# " + FORMAT + " key {key} content-sha256 {content}\n"


@dataclass(frozen=True)
class CachedRobot:
    """A robot file made from a URDF: its `text`, the cache entry `path` it is stored in (None
    when the cache folder cannot be written), its `key`, and whether it came from the cache."""

    text: str
    path: Path | None
    key: str
    hit: bool


def cache_folder() -> Path:
    """Where imported robot files are cached (see the module docstring); not created here."""
    if os.environ.get("BEATGUARD_CACHE_DIR"):
        return Path(os.environ["BEATGUARD_CACHE_DIR"]) / "urdf"
    from numba.misc.appdirs import AppDirs  # numba is a core dependency; its AppDirs follows XDG

    return Path(AppDirs(appname="beatguard", appauthor=False).user_cache_dir) / "urdf"


def _importer_fingerprint() -> list:
    sources = sorted(Path(__file__).resolve().parent.glob("*.py"))
    files = [(p.name, hashlib.sha256(p.read_bytes()).hexdigest()) for p in sources]
    versions = []
    for name in LIBRARIES:
        try:
            versions.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            versions.append((name, None))
    return [files, versions]


def cache_key(
    urdf: str | Path,
    *,
    srdf=None,
    package_dirs=(),
    packages: dict | None = None,
    shapes: dict | None = None,
    flange: str | None = None,
) -> str:
    """The SHA-256 (hex) of the inputs of `import_urdf` (module docstring); BadInput naming a
    file that cannot be read (the URDF, the SRDF, a mesh)."""
    from .urdf import collision_mesh_files, urdf_source

    urdf = Path(urdf).resolve()
    source = urdf_source(urdf)
    digest = hashlib.sha256()

    def part(label: str, data: bytes) -> None:
        digest.update(label.encode() + b"\0" + len(data).to_bytes(8, "little") + data)

    part("format", FORMAT.encode())
    part("urdf", source)
    part("urdf path", str(urdf).encode())
    if srdf is not None:
        try:
            part("srdf", Path(srdf).read_bytes())
        except OSError as exc:
            raise BadInput(f"{srdf}: cannot read: {exc.strerror}", field="srdf") from None
    for mesh in collision_mesh_files(urdf, source, package_dirs=package_dirs, packages=packages):
        try:
            part("mesh " + str(Path(mesh).resolve()), Path(mesh).read_bytes())
        except OSError as exc:
            raise BadInput(f"{mesh}: cannot read: {exc.strerror}", field="mesh") from None
    options = {
        "srdf": None if srdf is None else str(Path(srdf).resolve()),
        "package_dirs": [str(Path(d).resolve()) for d in package_dirs],
        "packages": {k: str(Path(v).resolve()) for k, v in sorted((packages or {}).items())},
        "shapes": dict(sorted((shapes or {}).items())),
        "flange": flange,
        "importer": _importer_fingerprint(),
    }
    part("options", json.dumps(options, sort_keys=True).encode())
    return digest.hexdigest()


def _verified(path: Path, key: str) -> str | None:
    """The robot file stored in `path` when its first line names `key` and the SHA-256 of the
    rest; None otherwise (missing, unreadable, corrupted or made for other inputs)."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    first, newline, rest = data.partition(b"\n")
    if not newline:
        return None
    expected = _HEADER.format(key=key, content=hashlib.sha256(rest).hexdigest()).encode()
    if first + newline != expected:
        return None
    try:
        return rest.decode("utf-8")
    except UnicodeDecodeError:
        return None


def _store(folder: Path, path: Path, key: str, text: str) -> bool:
    body = text.encode("utf-8")
    header = _HEADER.format(key=key, content=hashlib.sha256(body).hexdigest()).encode()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, partial = tempfile.mkstemp(dir=folder, prefix=f".{key[:16]}-", suffix=".partial")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(header + body)
            os.replace(partial, path)
        finally:
            if os.path.exists(partial):
                os.unlink(partial)
    except OSError:
        return False
    return True


def imported_robot(
    urdf: str | Path,
    *,
    srdf=None,
    package_dirs=(),
    packages: dict | None = None,
    shapes: dict | None = None,
    flange: str | None = None,
) -> CachedRobot:
    """The robot file `import_urdf` makes of `urdf` with these options, from the cache when a
    verified entry exists, else imported now and stored. BadInput from the importer (naming
    the element), or naming the `import` extra when it is missing. Paths are resolved first:
    two spellings of one file are one entry."""
    urdf, srdf = Path(urdf).resolve(), None if srdf is None else Path(srdf).resolve()
    package_dirs = tuple(Path(d).resolve() for d in package_dirs)
    packages = {k: Path(v).resolve() for k, v in (packages or {}).items()}
    key = cache_key(urdf, srdf=srdf, package_dirs=package_dirs, packages=packages, shapes=shapes, flange=flange)
    folder = cache_folder()
    path = folder / f"{key}.toml"
    text = _verified(path, key)
    if text is not None:
        return CachedRobot(text=text, path=path, key=key, hit=True)
    from .urdf import import_urdf

    try:
        imported = import_urdf(urdf, srdf=srdf, package_dirs=package_dirs, packages=packages, shapes=shapes, flange=flange)
    except ImportError as exc:
        raise BadInput(
            f"importing a URDF needs the import extra: pip install 'beatguard[import]' ({exc})", field="import"
        ) from None
    stored = _store(folder, path, key, imported.text)
    return CachedRobot(text=imported.text, path=path if stored else None, key=key, hit=False)

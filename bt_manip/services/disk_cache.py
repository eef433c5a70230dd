"""Tables that services compute once per robot description, kept on disk between processes.

The planning scene's self-collision grids (:mod:`bt_manip.services.collision`) depend only on the
robot's URDF (and its collision meshes), a few settings and the code that computes them. Building
them costs seconds (tens of thousands of pybullet distance queries); reading them back costs
milliseconds.

An entry is one ``.npz`` file (numpy arrays, no pickles) in :func:`cache_dir`, named by the kind and
a digest of its key; the key itself is stored in the file and compared when it is read. A
missing entry is a miss; an unreadable, incomplete or mismatching one is logged and rebuilt (never
an error). Writes go to a temporary file renamed into place, so concurrent processes never see
half-written entries.

Settings (environment):
    ``BT_MANIP_CACHE_DIR``: the folder (default ``$XDG_CACHE_HOME/bt_manip``, else ``~/.cache/bt_manip``).
    ``BT_MANIP_NO_CACHE=1``: neither read nor write entries (every table is rebuilt).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.errors import ServiceError
from bt_manip.urdf import read_urdf

log = logging.getLogger(__name__)

ENV_DIR = "BT_MANIP_CACHE_DIR"
ENV_DISABLE = "BT_MANIP_NO_CACHE"
#: Bumped when the file layout changes (every older entry becomes a miss).
FORMAT = 1
_KEY = "__key__"


def enabled() -> bool:
    """False when ``BT_MANIP_NO_CACHE`` is set to anything but ``""`` or ``0``."""
    return os.environ.get(ENV_DISABLE, "").strip() in ("", "0")


def cache_dir() -> Path:
    """The cache folder (not created here)."""
    explicit = os.environ.get(ENV_DIR)
    if explicit:
        return Path(explicit).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "bt_manip"


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def urdf_digest(urdf: Path) -> str:
    """sha256 over a URDF's bytes and those of every collision mesh it names.

    Mesh names are resolved as pybullet does (``package://`` stripped, relative to the URDF's
    folder); a mesh that cannot be read contributes its name only (pybullet will then complain
    about it itself).
    """
    urdf = Path(urdf)
    data = urdf.read_bytes()
    h = hashlib.sha256(data)
    try:
        doc = read_urdf(urdf)
    except ServiceError:
        return h.hexdigest()
    names = sorted({s.filename for lk in doc.links.values() for s in lk.collisions if s.kind == "mesh"} - {""})
    for name in names:
        rel = name[len("package://"):] if name.startswith("package://") else name
        h.update(name.encode())
        try:
            h.update(hashlib.sha256((urdf.parent / rel).read_bytes()).digest())
        except OSError:
            h.update(b"missing")
    return h.hexdigest()


def _canonical(key: Mapping[str, Any]) -> str:
    return json.dumps({"format": FORMAT, **key}, sort_keys=True, default=_plain)


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cache keys hold plain data, not {type(value).__name__}")


def entry_path(kind: str, key: Mapping[str, Any]) -> Path:
    """The file of the entry ``kind`` with ``key``."""
    digest = hashlib.sha256(_canonical(key).encode()).hexdigest()[:24]
    return cache_dir() / f"{kind}-{digest}.npz"


def load(kind: str, key: Mapping[str, Any], required: tuple[str, ...] = ()) -> dict[str, np.ndarray] | None:
    """The arrays of an entry, or None (a miss, caching disabled, or a bad entry: logged).

    Args:
        kind: The table's kind (the file name's prefix), e.g. ``"self_grids"``.
        key: Plain data (JSON-serialisable; numpy arrays allowed) that determines the table.
        required: Array names the entry must hold; one missing makes it a bad entry.
    """
    if not enabled():
        return None
    path = entry_path(kind, key)
    if not path.exists():
        log.debug("cache miss: %s", path)
        return None
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
        stored = str(arrays.pop(_KEY))
    except Exception as exc:  # a torn or foreign file: zipfile, numpy and key errors alike
        log.warning("cache entry %s is unreadable (%s): rebuilding it", path, exc)
        return None
    if stored != _canonical(key):
        log.warning("cache entry %s was written for another key: rebuilding it", path)
        return None
    missing = [n for n in required if n not in arrays]
    if missing:
        log.warning("cache entry %s lacks %s: rebuilding it", path, ", ".join(missing))
        return None
    log.debug("cache hit: %s", path)
    return arrays


def store(kind: str, key: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Path | None:
    """Write an entry (atomically); returns its path, or None when disabled or the folder is not
    writable (logged: the caller goes on with the tables it built)."""
    if not enabled():
        return None
    path = entry_path(kind, key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{kind}-", suffix=".npz", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                payload: dict[str, Any] = {_KEY: np.array(_canonical(key)), **arrays}
                np.savez(fh, **payload)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        log.warning("cannot write the cache entry %s (%s): going on without it", path, exc)
        return None
    log.debug("cache stored: %s", path)
    return path

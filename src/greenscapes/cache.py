"""The on-disk cache of site set-ups: arrays that are slow to compute and depend only on their inputs.

An entry is one ``.npz`` file (uncompressed: loading is a copy, not a decompression) under
:func:`cache_root` ``/<kind>/``, named by a SHA-256 :class:`Key` of everything its arrays depend on:
the inputs, the source files of the code that computes them, the versions of the numerical packages
and what changes their floating-point results (the BLAS thread settings: OpenBLAS splits a dot
product between its threads, so the last bits of a sum depend on their number). A cached result is
therefore the bit-identical result of computing it again in the same environment; an entry that
cannot be read (missing, truncated, written by another layout) is computed again and replaced.
Writes are atomic (a temporary file in the same folder, then ``os.replace``), so concurrent
processes at worst compute the same entry twice.

Each kind keeps its :data:`MAX_ENTRIES` most recently used entries (a read counts as a use):
edits of the code orphan the entries of the old code, and a write drops the least recently used
beyond the limit. An acoustic set-up takes about 8 MB on the demo site, 50 MB on a 700 000-voxel
park; ``rm -r`` the folder to reclaim all of it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import tempfile
import zipfile
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

#: Entries kept per kind (the least recently used beyond it are removed when one is written).
MAX_ENTRIES = 16


def cache_root() -> Path:
    """$GREENSCAPES_CACHE_DIR, else $XDG_CACHE_HOME/greenscapes, else ~/.cache/greenscapes."""
    if root := os.environ.get("GREENSCAPES_CACHE_DIR"):
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "greenscapes"


def package_versions(names: tuple[str, ...]) -> dict[str, str]:
    """The installed versions of the distributions ``names`` (from their metadata: nothing is
    imported)."""
    out = {}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "none"
    return out


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            return next(
                (line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")), ""
            )
    except OSError:
        return ""


def numeric_environment(packages: tuple[str, ...] = ("numpy", "scipy")) -> dict[str, Any]:
    """What the floating-point results of numpy/scipy code depend on besides its inputs: the
    versions of ``packages`` (numpy's and scipy's wheels bring their OpenBLAS), the machine
    and CPU model (OpenBLAS picks its kernels by CPU), and the thread settings OpenBLAS reads at
    start-up (its thread count: ``OPENBLAS_NUM_THREADS``, ``GOTO_NUM_THREADS``,
    ``OMP_NUM_THREADS``, else the CPUs it may use)."""
    names = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_CORETYPE")
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count() or 0
    return {
        "versions": package_versions(packages),
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "cpus": [os.cpu_count(), usable],
        "threads": {name: os.environ.get(name) for name in names},
    }


class Key:
    """A SHA-256 over labelled parts: JSON-able values, arrays (dtype, shape, bytes) and source
    files (their bytes); ``kind`` names the folder of its entries."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._digest = hashlib.sha256(kind.encode())

    def _label(self, label: str) -> None:
        self._digest.update(b"\0" + label.encode() + b"\0")

    def value(self, label: str, value: Any) -> Key:
        """A JSON-able value (sorted keys)."""
        self._label(label)
        self._digest.update(json.dumps(value, sort_keys=True).encode())
        return self

    def array(self, label: str, array: np.ndarray) -> Key:
        """An array: its dtype, shape and C-order bytes."""
        a = np.ascontiguousarray(array)
        self._label(label)
        self._digest.update(f"{a.dtype.str}{a.shape}".encode())
        self._digest.update(a.tobytes())
        return self

    def sources(self, *paths: str | Path) -> Key:
        """The bytes of source files (a change of the code that computes an entry invalidates it)."""
        for path in paths:
            self._label(Path(path).name)
            self._digest.update(Path(path).read_bytes())
        return self

    def hexdigest(self) -> str:
        return self._digest.hexdigest()


def entry_path(key: Key, root: Path | None = None) -> Path:
    """``<root>/<kind>/<digest>.npz`` (root: :func:`cache_root`)."""
    return (cache_root() if root is None else root) / key.kind / f"{key.hexdigest()}.npz"


def load_arrays(path: Path) -> dict[str, np.ndarray] | None:
    """The arrays of an entry (marked as used now), or None when it is missing or unreadable."""
    try:
        with np.load(path, allow_pickle=False) as stored:
            arrays = {name: stored[name] for name in stored.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return None
    with contextlib.suppress(OSError):
        os.utime(path)
    return arrays


def save_arrays(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an entry atomically; a folder that cannot be written leaves the cache as it was (the
    caller has its result already)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
    except OSError:
        return
    try:
        named: dict[str, Any] = arrays
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **named)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if not isinstance(exc, OSError):
            raise
        return
    _prune(path.parent, MAX_ENTRIES)


def _prune(folder: Path, keep: int) -> None:
    """Remove the least recently used entries of ``folder`` beyond ``keep``."""
    entries = []
    for entry in folder.glob("*.npz"):
        try:
            entries.append((entry.stat().st_mtime, entry.name, entry))
        except OSError:  # removed by another process meanwhile
            continue
    for *_, entry in sorted(entries, reverse=True)[keep:]:
        entry.unlink(missing_ok=True)

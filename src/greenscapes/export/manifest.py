"""The manifest every output folder holds: command, resolved config, versions, input hashes."""

from __future__ import annotations

import dataclasses
import hashlib
import platform
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from greenscapes import __version__

_PACKAGES = (
    "numpy", "scipy", "numba", "shapely", "pyproj", "osmium", "rasterio", "affine", "pillow",
    "scikit-image", "pyamg", "pvlib", "pandas", "trimesh", "embreex", "matplotlib",
)  # fmt: skip


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (remembered per path, size and modification time, since a city
    extract is hashed for the manifest and for the layout's site record)."""
    st = path.stat()
    return _sha256(str(path.resolve()), st.st_size, st.st_mtime_ns)


@lru_cache(maxsize=64)
def _sha256(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _config_dict(config: Any) -> Any:
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return {f.name: _config_dict(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if hasattr(config, "items"):
        return {str(k): _config_dict(v) for k, v in config.items()}
    if isinstance(config, Path):
        return str(config)
    return config


@lru_cache(maxsize=1)
def _versions() -> dict[str, str]:
    out = {"greenscapes": __version__, "python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def manifest(command: str, config: Any, inputs: list[Path], seed: int | None = None) -> dict[str, Any]:
    """The manifest record (deterministic: no timestamps, so equal runs give equal files)."""
    return {
        "command": command,
        "seed": seed,
        "config": _config_dict(config),
        "inputs": [{"path": str(p), "sha256": sha256_file(p)} for p in inputs],
        "versions": dict(_versions()),
    }

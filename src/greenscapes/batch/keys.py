"""A lot's seed and its resume record.

Seed: s_lot = the first 8 bytes of SHA-256(``"<lot id>\\0<seed>"``) as a big-endian integer,
shifted right by one bit (63 bits). A lot's random streams therefore depend on the lot and the
batch seed only, never on the worker, the order of the tasks or Python's salted ``hash()``.

Resume: each lot folder holds ``batch_lot.json``, written last and atomically, with the lot's key
(:func:`lot_key`: SHA-256 of the input file's SHA-256, the lot id, the batch configuration and the
code version), its summary row and the files it wrote with their sizes. A rerun skips a lot whose
record has the same key and whose listed files are all there with those sizes; any other lot is
designed again.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from greenscapes import __version__

#: The record of a finished lot, in its folder.
RECORD_FILE = "batch_lot.json"
#: Bumped when a lot folder's content changes meaning.
RECORD_VERSION = 1


def lot_seed(lot_id: str, seed: int) -> int:
    """The 63-bit seed of one lot (module docstring)."""
    digest = hashlib.sha256(f"{lot_id}\0{seed}".encode()).digest()
    return int.from_bytes(digest[:8], "big") >> 1


def lot_key(file_sha256: str, lot_id: str, configuration: dict[str, Any]) -> str:
    """Hex SHA-256 of what a lot's outputs depend on: the input file, the lot, the batch's
    ``configuration`` (JSON-able: request, site configuration, mode) and the code version."""
    record = {"version": RECORD_VERSION, "greenscapes": __version__, "sha256": file_sha256, "lot": lot_id,
              "configuration": configuration}  # fmt: skip
    return hashlib.sha256(json.dumps(record, sort_keys=True, default=str).encode()).hexdigest()


def file_sizes(folder: Path) -> dict[str, int]:
    """Relative path → size [bytes] of every file under ``folder`` (sorted; the record excluded)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and path.name != RECORD_FILE:
            out[path.relative_to(folder).as_posix()] = path.stat().st_size
    return out


def write_record(folder: Path, record: dict[str, Any]) -> None:
    """``batch_lot.json`` into ``folder``, atomically (temp file, rename). Not synced to the disk:
    a worker killed with its task leaves the page cache whole, and a record that an OS crash
    loses or truncates only has the lot placed again (:func:`finished_record` checks the record
    and the sizes of the files it lists, which a sync of the record alone never covered)."""
    tmp = folder / f".{RECORD_FILE}.tmp"
    tmp.write_text(json.dumps(record, indent=2, ensure_ascii=False, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, folder / RECORD_FILE)


def finished_record(folder: Path, key: str) -> dict[str, Any] | None:
    """The record of a lot finished with ``key`` whose files are complete, else None."""
    try:
        record = json.loads((folder / RECORD_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("key") != key:
        return None
    files = record.get("files")
    if not isinstance(files, dict):
        return None
    for name, size in files.items():
        path = folder / name
        if not path.is_file() or path.stat().st_size != size:
            return None
    return record

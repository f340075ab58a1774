"""Output folders that are never half-written, and never mixed with foreign files.

Files are written into a staging folder beside the target; only when every file is written does
the staging folder take the target's place (the previous folder, if any, is moved aside by one
rename and deleted after the second). On any error the staging folder is removed and the target
is left as it was.

A non-empty target is replaced only when it is a previous run of the same command (its
``manifest.json`` names that command) or when the caller says ``overwrite``; anything else is
refused before any work, so a typo in ``--out`` never deletes or merges into someone's folder.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from greenscapes.errors import OutputError


def _existing_ancestor(path: Path) -> Path:
    for parent in [path, *path.parents]:
        if parent.exists():
            return parent
    return Path.cwd()  # pragma: no cover - the root always exists


def previous_command(out_dir: Path) -> str | None:
    """The command recorded in ``out_dir/manifest.json``, or None (no manifest, unreadable)."""
    try:
        record = json.loads((out_dir / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    command = record.get("command") if isinstance(record, dict) else None
    return command if isinstance(command, str) else None


def check_output_dir(out_dir: Path, command: str, overwrite: bool = False) -> None:
    """Fail early (before any work) when ``out_dir`` cannot become the output of ``command``.

    Raises
    ------
    OutputError
        ``out_dir`` is a file, lies where we cannot write, or is a non-empty folder that is
        neither a previous ``command`` run nor allowed to be overwritten.
    """
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a directory")
    base = _existing_ancestor(out_dir.parent)
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputError(f"{out_dir}: cannot write in {base}")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not overwrite:
        found = previous_command(out_dir)
        if found != command:
            what = f"a 'greenscapes {found}' run" if found else "not a greenscapes run"
            raise OutputError(
                f"{out_dir}: folder is not empty ({what}); choose a new folder, or pass --overwrite "
                "to replace it"
            )


@contextmanager
def staged_output(out_dir: Path, command: str, overwrite: bool = False) -> Iterator[Path]:
    """Yield a staging folder beside ``out_dir``; on success it replaces ``out_dir`` whole.

    See the module docstring; :func:`check_output_dir` is applied first.
    """
    check_output_dir(out_dir, command, overwrite)
    parent = out_dir.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.staging-", dir=parent))
    try:
        yield stage
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=parent))
            os.replace(out_dir, old / "previous")
            os.replace(stage, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(stage, out_dir)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


#: The mode of a file written by :func:`write_atomic`: readable by all, as files written directly
#: are under the usual umask (a temporary file is private, 0o600).
FILE_MODE = 0o644


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write ``data`` (text as UTF-8, ``\\n`` line ends kept) to ``path`` through a temporary file
    in its folder (made if missing) and one rename, with :data:`FILE_MODE`; on an error the
    temporary file is removed and ``path`` left as it was."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as UTF-8 JSON, keys in insertion order, two-space indent."""
    path.write_text(json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n", encoding="utf-8")

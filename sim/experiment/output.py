"""Output safety: outputs are written to a temporary file beside the target and renamed
when complete, so a file is either whole or absent; unwritable paths are refused before
a run starts."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from tracks import InputError


class Interrupted(KeyboardInterrupt):
    """Ctrl-C at a known stage: the message says which, and what was kept."""


class OutputError(Exception):
    """An output could not be written (a full disk, an I/O error): the message names the
    file and says what was kept."""


def check_writable(path: Path, option: str) -> Path:
    """Refuse an output path whose folder cannot take a new file (before the run)."""
    path = Path(path)
    if path.exists() and path.is_dir():
        raise InputError(option, f"{path} is a folder; expected a file path")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.exists():
        raise InputError(option, f"the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(option, f"the folder {folder} is not writable")
    return path


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` on a temporary path in the target's folder, then rename it over
    ``path``; on any failure the temporary file is removed and ``path`` is untouched."""
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                    dir=path.parent if str(path.parent) else ".")
    os.close(fd)
    tmp = Path(tmp_name)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary files
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_json(path: Path, obj) -> None:
    def _write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(obj, fh, indent=2)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())

    atomic_write(path, _write)


TABLE_FORMATS = (".parquet", ".csv")


def check_table_path(path: Path, option: str) -> Path:
    """A table output path: writable, and ending in one of ``TABLE_FORMATS``."""
    if Path(path).suffix.lower() not in TABLE_FORMATS:
        raise InputError(option, f"expected a file ending in {' or '.join(TABLE_FORMATS)}, "
                         f"found {path}")
    return check_writable(path, option)


def write_table(path: Path, table) -> None:
    """A ``pyarrow.Table`` as Parquet (units kept in the schema) or CSV, by the suffix."""
    def _write(tmp: Path) -> None:
        if Path(path).suffix.lower() == ".csv":
            import pyarrow.csv as pacsv

            pacsv.write_csv(table, str(tmp))
        else:
            import pyarrow.parquet as pq

            pq.write_table(table, str(tmp), compression="zstd")

    atomic_write(path, _write)

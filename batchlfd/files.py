"""Files batchlfd writes: checked before any work is done, replaced atomically when written;
and JSON files it reads, with one-line errors.

A result written halfway (a crash, a full disk, Ctrl-C) never replaces a good file: the text
goes to a temporary file beside the target, which is then renamed over it.
"""

from __future__ import annotations

import json
import os
import tempfile
import tomllib
from pathlib import Path

from batchlfd.errors import BatchLfdError


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same directory + rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def refuse_special(path: str | Path, error: type[Exception]) -> None:
    """Raise `error` for a path that exists but is neither a file nor a directory: reading a
    FIFO blocks until something writes to it, a device never ends."""
    p = Path(path)
    if p.exists() and not p.is_file() and not p.is_dir():
        raise error(f"{path}: not a regular file (a pipe or device)")


def read_json_file(path: str | Path, error: type[Exception], what: str):
    """The JSON value in `path`; raises `error` with one line naming the file when it cannot
    be read, is not a regular file, is not UTF-8, is not JSON, or is nested too deeply to be
    `what`."""
    refuse_special(path, error)
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except RecursionError:
        raise error(f"{path}: nested too deeply to be {what}") from None
    except ValueError as exc:  # JSONDecodeError, or an integer of thousands of digits
        where = f" at line {exc.lineno}" if isinstance(exc, json.JSONDecodeError) else ""
        raise error(f"{path}: not valid JSON ({str(exc).split(':')[0]}{where})") from None


def read_toml_file(path: str | Path, error: type[Exception], what: str, label: str | None = None):
    """The TOML document in `path` (a dict); raises `error` with one line when it cannot be
    read (naming `path`), or is not UTF-8, not TOML or nested too deeply to be `what`
    (naming `label`, default `path`)."""
    label = str(path) if label is None else label
    refuse_special(path, error)
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise error(f"{label}: not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{label}: not valid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{label}: nested too deeply to be {what}") from None
    except ValueError as exc:  # e.g. an integer of thousands of digits
        raise error(f"{label}: not valid TOML: {str(exc).splitlines()[0][:120]}") from None


def _writable_dir(directory: Path, what: str) -> None:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".batchlfd-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise BatchLfdError(f"{what}: cannot write in {directory} ({exc.strerror})") from None


def check_output_file(path: str | Path, what: str, replace: bool = True) -> Path:
    """An output file we can write: not a directory or a device, in a directory we can
    create and write in, and (unless `replace`) not there already: a file named on the command
    line is never replaced unasked (--force asks). Raises BatchLfdError naming ``what`` (the
    flag) and the path."""
    path = Path(path)
    if path.is_dir():
        raise BatchLfdError(f"{what}: {path} is a directory, not a file")
    if path.exists() and not path.is_file():
        raise BatchLfdError(f"{what}: {path} is not a regular file")
    if not replace and path.exists():
        raise BatchLfdError(f"{what}: {path} exists already (pass --force to replace it)")
    _writable_dir(path.parent, what)
    return path


def check_output_dir(path: str | Path, what: str) -> Path:
    """An output directory we can create and write in (not an existing file)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise BatchLfdError(f"{what}: {path} exists and is not a directory")
    _writable_dir(path, what)
    return path

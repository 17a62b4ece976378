"""Write JSON documents: to stdout, or atomically to a file (never half-written)."""

from __future__ import annotations

import json
import os
import stat
import sys
import tempfile
from pathlib import Path

__all__ = ["dumps", "special_file", "write_text"]


def dumps(doc) -> str:
    """Canonical JSON text of a document: 2-space indent, key order as built, trailing newline."""
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def special_file(path) -> bool:
    """Whether ``path`` is a device or pipe that exists (``/dev/null``, ``/dev/stdout``): written to as it is,
    never replaced by a file of that name, as an atomic write would."""
    try:
        mode = Path(path).stat().st_mode
    except (OSError, ValueError):  # not there yet (or no valid path): an ordinary file to be
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def write_text(text: str, output: str | None) -> None:
    """Write ``text`` to ``output`` atomically (temp file + rename), or to stdout when ``None``/``-``.

    A device or pipe that exists (``/dev/null``, ``/dev/stdout``) is written to as it is, never replaced by a
    file.
    """
    if output in (None, "-"):
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    path = Path(output)
    if special_file(path):
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the permissions a plain open() would
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise

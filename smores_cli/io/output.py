"""Write JSON documents: to stdout, or atomically to a file (never half-written)."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

__all__ = ["dumps", "write_text"]


def dumps(doc) -> str:
    """Canonical JSON text of a document: 2-space indent, key order as built, trailing newline."""
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def write_text(text: str, output: str | None) -> None:
    """Write ``text`` to ``output`` atomically (temp file + rename), or to stdout when ``None``/``-``."""
    if output in (None, "-"):
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    path = Path(output)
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

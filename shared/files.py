"""Result files are written whole or not at all: each goes to a temporary name in the same folder and is renamed
over the final name when complete (``os.replace`` is atomic on one file system), so a run killed half-way never
leaves a truncated ``summary.json`` or splat that a later run would mistake for a result. Output folders are
checked once, naming the option, before any work starts."""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from shared.errors import InputError

__all__ = ["atomic_path", "write_text", "write_bytes", "write_json", "out_dir"]


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so writers that go by it still work); on a clean exit
    it replaces ``path``, on an exception it is removed and ``path`` is left as it was."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.stem}.{uuid.uuid4().hex[:8]}.tmp{p.suffix}")
    try:
        yield tmp
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docs)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: object, default=None) -> Path:  # noqa: ANN001 - json's default hook
    """``json.dumps(obj, indent=2)`` to ``path`` atomically (serialised first: a value JSON refuses writes nothing)."""
    return write_text(path, json.dumps(obj, indent=2, default=default))


def out_dir(path: str | Path, option: str = "--out") -> Path:
    """The output folder ``path``, created if missing; an ``InputError`` naming ``option`` when a file (or a file
    on its way) is in the way or it cannot be created."""
    p = Path(path)
    for q in (p, *p.parents):
        if q.exists() and not q.is_dir():
            what = "is a file" if q == p else f"is inside {q}, which is a file"
            raise InputError(f"{option} {p}: {what}, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{option} {p}: cannot create the folder ({e.strerror or e})") from e
    if not os.access(p, os.W_OK):
        raise InputError(f"{option} {p}: the folder is not writable")
    return p

"""Checkpoint files: written atomically, checked on reading.

A component's part of checkpoint n is one file, written to a temporary name, fsynced
and renamed, so a crash leaves either the old file or the new one, never half of one;
its SHA-256 goes into the orchestrator's manifest, which is written the same way once
every part is in. Reading a part checks it against the manifest's checksum.

Parts are pickled: they hold only the project's own plain data (dicts, lists, ints,
floats, generator states) and are read only from the component's own state directory.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from pathlib import Path
from typing import Any


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, partial or damaged; the message says which."""


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_part(path: Path, state: Any) -> str:
    """Write ``state`` to ``path``; return its SHA-256."""
    data = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
    _atomic_write(path, data)
    return hashlib.sha256(data).hexdigest()


def read_part(path: Path, sha256: str) -> Any:
    """The state in ``path``, which must have checksum ``sha256``."""
    try:
        data = path.read_bytes()
    except OSError:
        raise CheckpointError(f"checkpoint part {path} is missing") from None
    if hashlib.sha256(data).hexdigest() != sha256:
        raise CheckpointError(f"checkpoint part {path} is damaged (checksum mismatch)")
    return pickle.loads(data)


def write_manifest(directory: Path, number: int, manifest: dict[str, Any]) -> None:
    """Commit checkpoint ``number``: its manifest, with a checksum of its own."""
    body = json.dumps(manifest, sort_keys=True)
    record = {"checkpoint": number, "sha256": hashlib.sha256(body.encode()).hexdigest(), "manifest": manifest}
    _atomic_write(directory / f"checkpoint-{number:06d}.json", json.dumps(record).encode())


def read_manifests(directory: Path) -> tuple[list[tuple[int, dict[str, Any]]], list[str]]:
    """Every intact checkpoint in ``directory``, oldest first, and a note for each
    damaged one skipped.

    Raises:
        CheckpointError: there is no intact checkpoint.
    """
    intact, skipped = [], []
    for path in sorted(directory.glob("checkpoint-*.json")):
        try:
            record = json.loads(path.read_text())
            body = json.dumps(record["manifest"], sort_keys=True)
            if hashlib.sha256(body.encode()).hexdigest() != record["sha256"]:
                raise ValueError("checksum mismatch")
            intact.append((record["checkpoint"], record["manifest"]))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            skipped.append(f"skipped damaged checkpoint {path.name} ({exc})")
    if not intact:
        raise CheckpointError(f"no intact checkpoint in {directory}")
    return intact, skipped

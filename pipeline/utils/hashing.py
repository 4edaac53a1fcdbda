"""Stable identifiers derived from content or names (never from time or memory addresses)."""

from __future__ import annotations

import hashlib
from pathlib import Path

#: bytes read at a time when hashing a file
CHUNK = 1 << 20


def stable_token(*parts: object) -> str:
    """32-char lowercase hex token of the given parts (nuScenes-style, deterministic)."""
    return hashlib.md5("/".join(str(p) for p in parts).encode("utf-8")).hexdigest()


def stable_seed(*parts: object) -> int:
    """A 31-bit integer seed derived from the given parts."""
    return int(hashlib.sha256("/".join(str(p) for p in parts).encode("utf-8")).hexdigest()[:8], 16) & 0x7FFFFFFF


def sha256_file(path: str | Path) -> str:
    """Lowercase hex sha256 of a file's bytes, read in chunks (checkpoints and raw files can be large)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(CHUNK), b""):
            h.update(block)
    return h.hexdigest()

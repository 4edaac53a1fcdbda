"""Stable identifiers derived from content or names (never from time or memory addresses)."""

from __future__ import annotations

import hashlib


def stable_token(*parts: object) -> str:
    """32-char lowercase hex token of the given parts (nuScenes-style, deterministic)."""
    return hashlib.md5("/".join(str(p) for p in parts).encode("utf-8")).hexdigest()


def stable_seed(*parts: object) -> int:
    """A 31-bit integer seed derived from the given parts."""
    return int(hashlib.sha256("/".join(str(p) for p in parts).encode("utf-8")).hexdigest()[:8], 16) & 0x7FFFFFFF

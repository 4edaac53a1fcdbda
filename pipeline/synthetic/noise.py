"""Deterministic procedural noise for textures (no global RNG state).

Textures of the synthetic world are functions of *surface coordinates*, so a surface point has the
same colour from every viewpoint: the property self-supervised photometric losses rely on.

Value noise samples a fixed random lattice (1024 x 1024, wrapping) bilinearly with ``cv2.remap``;
each ``seed`` reads the lattice at its own offset.
"""

from __future__ import annotations

import cv2
import numpy as np

_LATTICE_SIZE = 1024
_LATTICE = np.random.default_rng(20251213).random((_LATTICE_SIZE, _LATTICE_SIZE), dtype=np.float32)
_ROW = 1024  # remap maps must be < 32767 per side: lay points out in rows of this length

_M1 = np.uint32(0x27D4EB2D)
_M2 = np.uint32(0x165667B1)
_M3 = np.uint32(0x9E3779B1)


def hash2(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """Integer lattice hash -> float32 in [0, 1). Same inputs always give the same value."""
    s = np.uint32((seed * 0x85EBCA6B) & 0xFFFFFFFF)
    h = (
        (np.asarray(ix).astype(np.int64).astype(np.uint32) * _M3)
        ^ (np.asarray(iy).astype(np.int64).astype(np.uint32) * _M2)
        ^ s
    )
    h ^= h >> np.uint32(15)
    h *= _M1
    h ^= h >> np.uint32(13)
    h *= _M2
    h ^= h >> np.uint32(16)
    return (h >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))


def _seed_offset(seed: int) -> tuple[float, float]:
    h = hash2(np.array([seed]), np.array([seed ^ 0x5BD1]), 977)[0]
    g = hash2(np.array([seed ^ 0x3C6E]), np.array([seed]), 991)[0]
    return float(h) * _LATTICE_SIZE, float(g) * _LATTICE_SIZE


def value_noise(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    """Smooth 2-D value noise in [0, 1) with a unit lattice (bilinear between lattice values)."""
    x = np.asarray(x)
    shape = x.shape
    n = x.size
    if n == 0:
        return np.zeros(shape, np.float32)
    ox, oy = _seed_offset(seed)
    pad = (-n) % _ROW
    mx = np.mod(np.ravel(x).astype(np.float64) + ox, _LATTICE_SIZE).astype(np.float32)
    my = np.mod(np.ravel(np.asarray(y)).astype(np.float64) + oy, _LATTICE_SIZE).astype(np.float32)
    if pad:
        mx = np.concatenate([mx, np.zeros(pad, np.float32)])
        my = np.concatenate([my, np.zeros(pad, np.float32)])
    out = cv2.remap(_LATTICE, mx.reshape(-1, _ROW), my.reshape(-1, _ROW), cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return out.ravel()[:n].reshape(shape)


def fbm(x: np.ndarray, y: np.ndarray, seed: int, octaves: int = 4, lacunarity: float = 2.03) -> np.ndarray:
    """Fractal sum of value-noise octaves, normalised to [0, 1)."""
    total = np.zeros(np.shape(x), dtype=np.float32)
    amp, norm, freq = 1.0, 0.0, 1.0
    for k in range(octaves):
        total += np.float32(amp) * value_noise(x * freq, y * freq, seed + 101 * k)
        norm += amp
        amp *= 0.5
        freq *= lacunarity
    return total / np.float32(norm)


def cell_random(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """One random number per integer cell (e.g. per window, per paving slab)."""
    return hash2(np.asarray(ix, dtype=np.int64), np.asarray(iy, dtype=np.int64), seed)

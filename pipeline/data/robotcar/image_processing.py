"""The processed RobotCar image: a raw stereo/left GBRG mosaic -> the 8-bit RGB PNG of the crop setting.

Steps (:func:`process_frame`): decode the mosaic (:func:`decode_raw_png`), demosaic it (OpenCV bilinear,
docs/reference/raw_formats.md §A4), undistort it with the camera model's LUT (one bilinear remap,
docs/reference/raw_formats.md §A5), crop it to the setting's ``(x0, y0, w, h)`` of the undistorted 1280x960 image and
resize it (``INTER_AREA``) to the setting's size (docs/reference/datasets.md §1.5-1.6), then encode it as PNG
(:func:`encode_png`). The crop and the integer part of the downscale are composed into the LUT once per
extraction (:func:`crop_maps`), so each frame is remapped only at the resolution it needs. Pure functions of
their inputs: they run in the extraction's worker processes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.config import CropSetting
from pipeline.data.errors import truncated_image
from pipeline.data.robotcar import raw
from pipeline.data.robotcar.intrinsics import UNDISTORTED_HEIGHT, UNDISTORTED_WIDTH

#: Processed-image PNG parameters: none, i.e. OpenCV's speed-tuned default (zlib level 1, RLE strategy and
#: the SUB filter only). Measured on 512x256 frames: ~1.5x faster than an explicit level 1 (which turns on
#: libpng's adaptive filtering) and 2.3x faster than level 3, for files 8 % larger than level 3. Lossless,
#: and fixed, so the bytes depend only on the pixels (and the bundled libpng/zlib).
IMAGE_PNG_PARAMS: tuple[int, ...] = ()
#: Pixel centres are at integers; a pixel spans [i - 0.5, i + 0.5).
PIXEL_CENTRE = 0.5
#: False: remap at an integer multiple of the output size, then an exact box average (crop_maps).
EXACT_RESAMPLING = False


@dataclass(frozen=True, eq=False)
class CropMaps:
    """Where to sample the raw (demosaiced) image for every pixel of the remap output, as OpenCV
    fixed-point maps (``cv2.convertMaps`` ``CV_16SC2``; ``cv2.remap`` quantises float maps to the same
    1/32 px internally, so converting once only saves work). ``size`` is the final (width, height); the
    remap output (the maps' shape) is ``size`` times the integer factors of :func:`resample_factors`."""

    xy: np.ndarray
    frac: np.ndarray
    size: tuple[int, int]


def resample_factors(setting: CropSetting) -> tuple[int, int]:
    """``(floor(w / out_w), floor(h / out_h))``, at least 1: the integer part of the downscale."""
    _, _, w, h = setting.crop
    out_w, out_h = setting.size
    return max(1, w // out_w), max(1, h // out_h)


def _bilinear_grid(lut: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of a 2-D array at the grid ``ys x xs`` (float64; exact at integer positions)."""
    lut = np.asarray(lut, dtype=np.float64)

    def axis(p: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        i0 = np.clip(np.floor(p).astype(np.int64), 0, n - 2)
        return i0, p - i0

    ix, fx = axis(xs, lut.shape[1])
    iy, fy = axis(ys, lut.shape[0])
    top = lut[iy][:, ix] * (1 - fx) + lut[iy][:, ix + 1] * fx
    bottom = lut[iy + 1][:, ix] * (1 - fx) + lut[iy + 1][:, ix + 1] * fx
    return top * (1 - fy)[:, None] + bottom * fy[:, None]


def crop_maps(map_x: np.ndarray, map_y: np.ndarray, setting: CropSetting, exact: bool = False) -> CropMaps:
    """Compose the crop (and the integer part of the downscale) into the LUT, once per extraction.

    ``exact=True``: the LUT rows/columns of the crop; the frame is remapped at full crop resolution and
    then ``INTER_AREA``-resized to the size (the literal "undistort -> crop -> resize" of docs/reference/datasets.md
    §1.5).

    Default (``exact=False``, what the extractor uses, :data:`EXACT_RESAMPLING`): the LUT is sampled
    (bilinearly, it is smooth) at the pixel centres of an intermediate grid of ``f x`` the output size,
    ``f`` = :func:`resample_factors`, so the remap produces only that grid and the ``INTER_AREA`` step is an
    exact ``f x f`` box average. The pixel-centre geometry (hence the intrinsics) is the same; when the
    crop is an integer multiple of the size (``Mstar``: 1152x640 -> 576x320) the output is bit-identical to
    the exact path, otherwise (``M``: 2.5x) it differs by ~0.3 grey levels on average, and the remap +
    resize cost drops by half (bench/extract_throughput.py).
    """
    x0, y0, w, h = setting.crop
    out_w, out_h = setting.size
    if exact:
        mx = map_x[y0 : y0 + h, x0 : x0 + w]
        my = map_y[y0 : y0 + h, x0 : x0 + w]
    else:
        fx, fy = resample_factors(setting)
        iw, ih = out_w * fx, out_h * fy
        xs = x0 + (np.arange(iw) + PIXEL_CENTRE) * (w / iw) - PIXEL_CENTRE
        ys = y0 + (np.arange(ih) + PIXEL_CENTRE) * (h / ih) - PIXEL_CENTRE
        mx, my = _bilinear_grid(map_x, xs, ys), _bilinear_grid(map_y, xs, ys)
    xy, frac = cv2.convertMaps(np.ascontiguousarray(mx, np.float32), np.ascontiguousarray(my, np.float32), cv2.CV_16SC2)
    return CropMaps(xy, frac, (int(out_w), int(out_h)))


def decode_raw_png(path: Path) -> np.ndarray:
    """Read a stereo/left PNG: must be an 8-bit single-channel 1280x960 Bayer mosaic (docs/reference/raw_formats.md
    §A4)."""
    data = np.fromfile(path, dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise raw.RobotCarFormatError(f"{path}: expected a readable PNG, got an undecodable file of {data.size} bytes")
    cut = truncated_image(data)
    if cut:
        raise raw.RobotCarFormatError(f"{path}: expected a complete Bayer PNG, got {cut}")
    if img.ndim != 2 or img.dtype != np.uint8 or img.shape != (UNDISTORTED_HEIGHT, UNDISTORTED_WIDTH):
        raise raw.RobotCarFormatError(
            f"{path}: expected an 8-bit single-channel {UNDISTORTED_WIDTH}x{UNDISTORTED_HEIGHT} Bayer PNG, "
            f"got dtype {img.dtype} shape {img.shape}"
        )
    return img


def process_mosaic(mosaic: np.ndarray, maps: CropMaps) -> np.ndarray:
    """GBRG mosaic -> processed image (BGR order, as ``cv2.imencode`` expects): demosaic, remap, resize.

    ``COLOR_BayerGR2BGR`` is the BGR twin of :data:`raw.GBRG_TO_RGB` (same interpolation, channels reversed).
    """
    bgr = cv2.cvtColor(mosaic, cv2.COLOR_BayerGR2BGR)
    und = cv2.remap(bgr, maps.xy, maps.frac, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    h, w = maps.frac.shape
    if (w, h) == maps.size:
        return und
    return cv2.resize(und, maps.size, interpolation=cv2.INTER_AREA)


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an 8-bit image (BGR order) with the fixed :data:`IMAGE_PNG_PARAMS`."""
    ok, buf = cv2.imencode(".png", image, list(IMAGE_PNG_PARAMS))
    if not ok:  # pragma: no cover - cv2 failure
        raise OSError("PNG encoding failed")
    return buf.tobytes()


def process_frame(src: Path, dst: Path, maps: CropMaps) -> None:
    """Write the processed image of the raw PNG ``src`` to ``dst`` (module docstring)."""
    dst.write_bytes(encode_png(process_mosaic(decode_raw_png(src), maps)))

"""Intrinsics of the processed RobotCar image: undistorted 1280x960 -> crop -> resize (docs/reference/datasets.md §1.6).

Convention (the project's, ``pipeline/geometry/camera.py``): pixel (u, v) has integer values at pixel
**centres**, so the SDK model file's ``fx fy cx cy`` (docs/reference/raw_formats.md §A5) apply to the undistorted image
as is.

* Crop ``(x0, y0, w, h)``: ``cx -= x0``, ``cy -= y0``; focal lengths unchanged.
* Resize ``w x h -> W x H`` with ``sx = W / w``, ``sy = H / h``. ``cv2.resize`` maps the output pixel
  centre ``j`` to the input position ``(j + 0.5) / sx - 0.5`` (pixel centres aligned, not pixel corners),
  so a point at input ``x`` lands at output ``(x + 0.5) sx - 0.5``:

      fx' = fx sx,   fy' = fy sy,   cx' = (cx + 0.5) sx - 0.5,   cy' = (cy + 0.5) sy - 0.5

  This is what the images written by the extractor obey (:func:`processed_intrinsics`).
* The docs/reference/datasets.md §1.6 table (and RNW's ``ResizeWithIntrinsic``) scales the principal point as
  ``cx' = cx sx`` (the pixel-corner convention): :func:`corner_convention_intrinsics`. The two differ by
  ``0.5 (1 - s)`` pixels (0.3 px for the ADDS 2.5x downscale); the focal lengths are identical.

Settings (``params.yaml`` ``extract.robotcar.settings``, from docs/reference/datasets.md §1.6):

==========  =====================  =========  ======================  ==================================
setting     crop (x0, y0, w, h)    size       fx = fy (px)            note
==========  =====================  =========  ======================  ==================================
``M``       (0, 160, 1280, 640)    512x256    393.2176                ADDS geometry (the default)
``Mstar``   (64, 160, 1152, 640)   576x320    491.5220                RNW / STEPS
``paper``   (64, 144, 1152, 672)   576x320    491.52 / 468.12         anisotropic (sx 0.5, sy 0.476)
==========  =====================  =========  ======================  ==================================

**Not copied: ADDS's fy bug.** ADDS normalises fy by the *uncropped* height 960 although its images are the
640-row crop, so its fy is 2/3 of the geometric value (262.14 instead of 393.22 at 512x256; docs/reference/datasets.md
§1.6, "ADDS code" row). We use the geometric fy, which is what the pixels obey.

**Why the default is not the paper's 1152x672 -> 576x320:** docs/reference/datasets.md §1.6 found no public repository
that uses a 1152x672 crop (RNW/STEPS use 1152x640, ADDS 1280x640), and 672 -> 320 is a different scale
than 1152 -> 576, so it would squash the image vertically (fx != fy). ``paper`` stays available as a
setting; ``M`` (the ADDS geometry, matching the 451/411 ADDS test protocol, docs/reference/datasets.md §1.7) is the
default.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.config import ConfigError, CropSetting

#: The stereo/left frame and therefore the undistorted image (the LUT's size), docs/reference/raw_formats.md §A4/A5.
UNDISTORTED_WIDTH = 1280
UNDISTORTED_HEIGHT = 960

#: cv2.resize aligns pixel centres: output pixel j covers input [j / s, (j + 1) / s), centre (j + 0.5) / s - 0.5.
PIXEL_CENTRE_OFFSET = 0.5


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (pixels, centres at integers) of an image of ``width x height``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def as_matrix(self) -> list[list[float]]:
        return [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]


def check_crop(setting: CropSetting, width: int = UNDISTORTED_WIDTH, height: int = UNDISTORTED_HEIGHT) -> None:
    """Raise :class:`ConfigError` unless the crop lies inside the ``width x height`` image and sizes are positive."""
    x0, y0, w, h = setting.crop
    out_w, out_h = setting.size
    if w <= 0 or h <= 0 or out_w <= 0 or out_h <= 0:
        raise ConfigError(f"crop {setting.crop} -> size {setting.size}: expected positive sizes")
    if x0 < 0 or y0 < 0 or x0 + w > width or y0 + h > height:
        raise ConfigError(f"crop {setting.crop}: expected (x0, y0, w, h) inside the {width}x{height} undistorted image")


def crop_intrinsics(k: Intrinsics, x0: int, y0: int, w: int, h: int) -> Intrinsics:
    """Intrinsics of the ``(x0, y0, w, h)`` crop: the principal point moves by the crop origin."""
    return Intrinsics(k.fx, k.fy, k.cx - x0, k.cy - y0, int(w), int(h))


def resize_intrinsics(k: Intrinsics, out_w: int, out_h: int) -> Intrinsics:
    """Intrinsics after ``cv2.resize`` to ``out_w x out_h`` (pixel-centre alignment, module docstring)."""
    sx = out_w / k.width
    sy = out_h / k.height
    return Intrinsics(
        fx=k.fx * sx,
        fy=k.fy * sy,
        cx=(k.cx + PIXEL_CENTRE_OFFSET) * sx - PIXEL_CENTRE_OFFSET,
        cy=(k.cy + PIXEL_CENTRE_OFFSET) * sy - PIXEL_CENTRE_OFFSET,
        width=int(out_w),
        height=int(out_h),
    )


def model_intrinsics(fx: float, fy: float, cx: float, cy: float) -> Intrinsics:
    """The model file's intrinsics (docs/reference/raw_formats.md §A5) as an :class:`Intrinsics` of the undistorted
    image."""
    return Intrinsics(fx, fy, cx, cy, UNDISTORTED_WIDTH, UNDISTORTED_HEIGHT)


def processed_intrinsics(k: Intrinsics, setting: CropSetting) -> Intrinsics:
    """Crop then resize: the intrinsics of the images the extractor writes (pixel-centre convention)."""
    check_crop(setting, k.width, k.height)
    x0, y0, w, h = setting.crop
    return resize_intrinsics(crop_intrinsics(k, x0, y0, w, h), *setting.size)


def corner_convention_intrinsics(k: Intrinsics, setting: CropSetting) -> Intrinsics:
    """The docs/reference/datasets.md §1.6 table's numbers: ``cx' = (cx - x0) sx`` (no half-pixel shift). For comparison
    only."""
    check_crop(setting, k.width, k.height)
    x0, y0, w, h = setting.crop
    out_w, out_h = setting.size
    sx, sy = out_w / w, out_h / h
    return Intrinsics(k.fx * sx, k.fy * sy, (k.cx - x0) * sx, (k.cy - y0) * sy, int(out_w), int(out_h))

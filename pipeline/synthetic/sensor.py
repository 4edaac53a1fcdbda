"""The camera's sensor: auto-exposure, photo-electrons, noise, saturation, quantisation, display transfer.

Scene radiance reaches the sensor in physical units (cd/m^2 per colour channel, the renderer's linear HDR
image).  One model for every condition; only the light differs:

* **Auto-exposure** meters a coarse copy of the frame: it finds the exposure product ``H = t * g``
  (exposure time times analogue gain) at which the mean of the *clipped* linear signal is
  :data:`METERING_TARGET` of full scale (lights that saturate count as full scale, not as their HDR value),
  but no larger than the ``H`` at which the brightest :data:`HIGHLIGHT_FRACTION` of the metering zones
  reach full scale (highlight protection, as machine-vision cameras do: lit windows and lamps at night pull
  the exposure down).  The exposure time takes as much of ``H`` as the frame period allows
  (``t <= 1 / frame rate``), the gain the rest, up to :data:`MAX_GAIN`; beyond that the frame stays
  under-exposed (dark night streets).
* **Photo-electrons** ``e = L * t * ELECTRONS_PER_CD_S`` (:data:`ELECTRONS_PER_CD_S`: electrons per second
  per cd/m^2 for a pixel, from the optics and the pixel: illuminance ``pi L / (4 N^2)`` on the sensor at
  f/2.4 with lens transmission 0.85, 3.75 um pixels (1.4e-11 m^2), ~4.1e15 photons per lm s, quantum
  efficiency x colour filter x fill factor ~0.12), clipped at the full well.
* **Noise**: shot noise with the Poisson variance ``e`` (drawn as a Gaussian of that variance, the Poisson
  law's limit, exact in the mean and variance; below ~20 e- the read noise dominates anyway) plus Gaussian
  read noise of :data:`READ_NOISE_E` electrons; both are amplified by the gain.  Standard normal deviates are
  drawn by inverse-transform sampling: 16 random bits per value index a table of the normal quantiles at
  the 2^16 mid-probabilities (exact to the table's resolution, tails cut at 4.3 sigma; several times
  faster than a Gaussian generator on megapixel frames).
* **ADC**: ``DN = black + g * (e + noise) * DN_PER_E``, rounded to integers (quantisation after the gain)
  and clipped to ``[0, 2^bits - 1]`` (saturation at the ADC maximum when the gain is above 1, at the full
  well otherwise).
* **Display**: the black level is subtracted, the result scaled to [0, 1] and encoded with the sRGB
  transfer function, then quantised to 8 bits as the PNG / JPEG writers store it.

Constants are those of a typical 1/3" global-shutter CCD of the kind both datasets used (9 ke- full well,
~10 e- read noise, 12-bit ADC, 24 dB of analogue gain); one sensor stands in for both cameras, only the frame
rate (the exposure cap) differs.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

FULL_WELL_E = 9000.0
READ_NOISE_E = 10.0
ADC_BITS = 12
ADC_MAX = 2**ADC_BITS - 1
BLACK_LEVEL_DN = 64.0
DN_PER_E = (ADC_MAX - BLACK_LEVEL_DN) / FULL_WELL_E  # at unit gain the full well fills the ADC range
ELECTRONS_PER_CD_S = 800.0
MAX_GAIN = 16.0  # 24 dB
MIN_EXPOSURE_S = 20e-6
DEFAULT_FRAME_HZ = 16.0
METERING_TARGET = 0.18  # mean clipped linear signal / full scale ("18 % grey")
HIGHLIGHT_FRACTION = 0.02  # at most this fraction of the metering zones is driven past full scale
_NORMAL_TABLE_BITS = 16
_METERING_SIZE = (64, 48)  # the meter looks at a coarse copy of the frame
_METERING_STEPS = 40  # bisection steps on log H


@dataclass(frozen=True)
class Exposure:
    """The auto-exposure's choice for one frame."""

    time_s: float  # exposure time (s)
    gain: float  # analogue gain (>= 1)

    @property
    def product(self) -> float:
        return self.time_s * self.gain


def _signal_fraction(radiance: np.ndarray, product: float) -> np.ndarray:
    """Linear signal as a fraction of full scale (before clipping) at exposure product ``H = t g``."""
    return radiance * (ELECTRONS_PER_CD_S * product / FULL_WELL_E)


def meter(radiance: np.ndarray, frame_hz: float | None = None) -> Exposure:
    """Auto-exposure from the HDR frame (H,W,3) in cd/m^2: exposure time capped by the frame period, then
    gain capped at :data:`MAX_GAIN`."""
    small = cv2.resize(radiance, _METERING_SIZE, interpolation=cv2.INTER_AREA).astype(np.float64)
    # The meter reads luminance (Rec. 709 weights), clipped at full scale.
    lum = small @ np.array([0.2126, 0.7152, 0.0722])
    lo, hi = np.log(1e-7), np.log(1e3)  # bracket of log H (s)
    for _ in range(_METERING_STEPS):
        mid = 0.5 * (lo + hi)
        mean = np.clip(_signal_fraction(lum, np.exp(mid)), 0.0, 1.0).mean()
        lo, hi = (mid, hi) if mean < METERING_TARGET else (lo, mid)
    brightest = float(np.quantile(lum, 1.0 - HIGHLIGHT_FRACTION))
    product = min(float(np.exp(0.5 * (lo + hi))), FULL_WELL_E / (ELECTRONS_PER_CD_S * max(brightest, 1e-12)))
    t_max = 1.0 / (frame_hz or DEFAULT_FRAME_HZ)
    t = float(np.clip(product, MIN_EXPOSURE_S, t_max))
    return Exposure(t, float(np.clip(product / t, 1.0, MAX_GAIN)))


def incident_exposure(illuminance_lx: float, frame_hz: float | None = None) -> Exposure:
    """A fixed exposure set by incident-light metering (the photographer's meter at the subject): an 18 %
    grey card under ``illuminance_lx`` lands at :data:`METERING_TARGET` of full scale, whatever the frame shows."""
    grey_cd_m2 = 0.18 * illuminance_lx / np.pi
    product = METERING_TARGET * FULL_WELL_E / (ELECTRONS_PER_CD_S * grey_cd_m2)
    t = float(np.clip(product, MIN_EXPOSURE_S, 1.0 / (frame_hz or DEFAULT_FRAME_HZ)))
    return Exposure(t, float(np.clip(product / t, 1.0, MAX_GAIN)))


def electrons(radiance: np.ndarray, exposure: Exposure) -> np.ndarray:
    """Expected photo-electrons per pixel and channel (before noise and the full-well clip)."""
    return radiance * np.float32(ELECTRONS_PER_CD_S * exposure.time_s)


def _normal_table() -> np.ndarray:
    from scipy.special import ndtri

    n = 2**_NORMAL_TABLE_BITS
    return ndtri((np.arange(n) + 0.5) / n).astype(np.float32)


_NORMAL_QUANTILES = _normal_table()


def standard_normal(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal deviates (float32) by inverse-transform sampling of 16-bit uniform integers."""
    count = int(np.prod(shape))
    index = np.frombuffer(rng.bytes(2 * count), dtype=np.uint16)
    return _NORMAL_QUANTILES[index].reshape(shape)


def capture(radiance: np.ndarray, exposure: Exposure, rng: np.random.Generator | None) -> np.ndarray:
    """Digital numbers (uint16, black level included) of the frame; ``rng`` None: noise-free."""
    e = electrons(radiance, exposure)
    if rng is not None:
        noise = standard_normal(rng, e.shape)
        sigma = np.maximum(e, 0.0)
        sigma += np.float32(READ_NOISE_E**2)
        np.sqrt(sigma, out=sigma)
        noise *= sigma
        e += noise
    np.minimum(e, np.float32(FULL_WELL_E), out=e)
    e *= np.float32(exposure.gain * DN_PER_E)
    e += np.float32(BLACK_LEVEL_DN)
    np.rint(e, out=e)
    np.clip(e, 0, ADC_MAX, out=e)
    return e.astype(np.uint16)


def _srgb_encode(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 0.0031308), 1 / 2.4) - 0.055)


def _display_table() -> np.ndarray:
    dn = np.arange(ADC_MAX + 1, dtype=np.float64)
    linear = np.clip((dn - BLACK_LEVEL_DN) / (ADC_MAX - BLACK_LEVEL_DN), 0.0, 1.0)
    return (np.round(_srgb_encode(linear) * 255.0) / 255.0).astype(np.float32)


_DISPLAY = _display_table()


def display(dn: np.ndarray) -> np.ndarray:
    """Display-referred image in [0, 1], on the 8-bit grid (``round(x * 255)`` is exact)."""
    return _DISPLAY[dn]


def snr(radiance: np.ndarray, exposure: Exposure) -> np.ndarray:
    """Signal-to-noise ratio of each pixel's luminance (H,W) from its (H,W,3) radiance: expected electrons
    combined with the Rec. 709 weights over the noise of that combination (channels independent)."""
    weights = (0.2126, 0.7152, 0.0722)
    signal = np.zeros(radiance.shape[:2], np.float32)
    variance = np.zeros(radiance.shape[:2], np.float32)
    for c, w in enumerate(weights):
        e = np.minimum(electrons(radiance[..., c], exposure), np.float32(FULL_WELL_E))
        signal += np.float32(w) * e
        variance += np.float32(w * w) * (e + np.float32(READ_NOISE_E**2))
    return signal / np.sqrt(variance)

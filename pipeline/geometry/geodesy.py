"""UTM <-> WGS84 latitude/longitude (transverse Mercator, Krueger series to third order in n).

The series of Krueger (1912) as given by Karney (2011), "Transverse Mercator with an accuracy of a few
nanometres", eqs. 35-36: to third order the error is well under a millimetre within a UTM zone. Pure
functions of numpy arrays; angles in degrees, lengths in metres.
"""

from __future__ import annotations

import numpy as np

WGS84_A_M = 6_378_137.0
WGS84_F = 1.0 / 298.257223563
UTM_K0 = 0.9996
UTM_FALSE_EASTING_M = 500_000.0
UTM_FALSE_NORTHING_SOUTH_M = 10_000_000.0

_N = WGS84_F / (2.0 - WGS84_F)
_A = WGS84_A_M / (1.0 + _N) * (1.0 + _N**2 / 4.0 + _N**4 / 64.0)
_ALPHA = (_N / 2 - 2 * _N**2 / 3 + 5 * _N**3 / 16, 13 * _N**2 / 48 - 3 * _N**3 / 5, 61 * _N**3 / 240)
_BETA = (_N / 2 - 2 * _N**2 / 3 + 37 * _N**3 / 96, _N**2 / 48 + _N**3 / 15, 17 * _N**3 / 480)
_DELTA = (2 * _N - 2 * _N**2 / 3 - 2 * _N**3, 7 * _N**2 / 3 - 8 * _N**3 / 5, 56 * _N**3 / 15)


def utm_central_meridian_deg(zone: int) -> float:
    if not 1 <= zone <= 60:
        raise ValueError(f"expected a UTM zone number in 1..60, got {zone}")
    return 6.0 * zone - 183.0


def utm_to_wgs84(northing, easting, zone: int, northern: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(latitude, longitude) in degrees of UTM ``northing``/``easting`` (m) in ``zone``."""
    n0 = 0.0 if northern else UTM_FALSE_NORTHING_SOUTH_M
    xi = (np.asarray(northing, dtype=np.float64) - n0) / (UTM_K0 * _A)
    eta = (np.asarray(easting, dtype=np.float64) - UTM_FALSE_EASTING_M) / (UTM_K0 * _A)
    xi_p, eta_p = xi.copy(), eta.copy()
    for j, b in enumerate(_BETA, start=1):
        xi_p -= b * np.sin(2 * j * xi) * np.cosh(2 * j * eta)
        eta_p -= b * np.cos(2 * j * xi) * np.sinh(2 * j * eta)
    chi = np.arcsin(np.sin(xi_p) / np.cosh(eta_p))
    lat = chi.copy()
    for j, d in enumerate(_DELTA, start=1):
        lat += d * np.sin(2 * j * chi)
    lon = np.deg2rad(utm_central_meridian_deg(zone)) + np.arctan2(np.sinh(eta_p), np.cos(xi_p))
    return np.rad2deg(lat), np.rad2deg(lon)


def wgs84_to_utm(latitude, longitude, zone: int) -> tuple[np.ndarray, np.ndarray]:
    """(northing, easting) in metres of WGS84 ``latitude``/``longitude`` (degrees) in ``zone``."""
    lat = np.deg2rad(np.asarray(latitude, dtype=np.float64))
    dlon = np.deg2rad(np.asarray(longitude, dtype=np.float64) - utm_central_meridian_deg(zone))
    c = 2.0 * np.sqrt(_N) / (1.0 + _N)
    t = np.sinh(np.arctanh(np.sin(lat)) - c * np.arctanh(c * np.sin(lat)))
    xi_p = np.arctan2(t, np.cos(dlon))
    eta_p = np.arctanh(np.sin(dlon) / np.sqrt(1.0 + t * t))
    xi, eta = xi_p.copy(), eta_p.copy()
    for j, a in enumerate(_ALPHA, start=1):
        xi += a * np.sin(2 * j * xi_p) * np.cosh(2 * j * eta_p)
        eta += a * np.cos(2 * j * xi_p) * np.sinh(2 * j * eta_p)
    n0 = np.where(lat < 0, UTM_FALSE_NORTHING_SOUTH_M, 0.0)
    return n0 + UTM_K0 * _A * xi, UTM_FALSE_EASTING_M + UTM_K0 * _A * eta

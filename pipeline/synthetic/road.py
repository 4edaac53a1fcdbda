"""The road of the procedural world: centre line, ground height and cross-section.

Frames: the world frame is metric with ``z`` up.  Points near the road are addressed by ``(x, d)``: the
abscissa ``x`` of the centre line ``y = c(x)`` and the signed offset ``d`` along its left normal
``n(x) = (-sin th, cos th)`` (positive = left of the direction of increasing ``x``), so
``place(x, d) = (x, c(x)) + d n(x)``; :meth:`Road.local` inverts it exactly (the foot of the
perpendicular, by Newton's method).

* **Centre line**: the heading ``th(x) = atan c'(x)`` is piecewise linear in ``x`` (straights and turns of
  constant ``dth/dx = k``), so ``c`` has a closed form per piece, ``c = c_i + (ln cos th_i - ln cos th(x)) / k``
  (``c_i + tan(th_i) (x - x_i)`` on a straight).  The plane curvature of a turn is ``k cos th``.
* **Ground height** ``h(X)`` is a function of the world ``X`` only (the road runs roughly along ``x``):
  a C1 piecewise quadratic, ``h = a_i + b_i u + q_i u^2`` with ``u = X - X_i``: constant grades
  (``|b| <= max_grade``) joined by parabolic vertical curves, as roads are designed.  Because every piece is
  a quadratic, a ray meets the ground in closed form (:func:`first_height_crossing`).
* **Cross-section**, per section between two junctions (one street type each): carriageway
  ``|d| < half_width(x)`` at height ``h``; beyond it everything is raised by ``kerb_height`` (pavement of
  ``pavement(x, side)``, then the section's fill on that side: grass, paving or a car park's asphalt).
  Half-widths and pavements change linearly across the junction band.  A junction at ``x_j`` on a
  straight piece has side streets (one side or both): carriageway where the along-road distance to
  ``x_j`` is below the side street's half-width, pavement for the next ``pavement`` metres, from the main
  road's kerb out to ``length`` metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

# Ground material ids shared with world.py (kept equal to its constants; world imports them from here).
ASPHALT, PAVEMENT, KERB, GRASS = 0, 1, 2, 11
_NEWTON_STEPS = 3  # foot-point iterations: < 0.1 mm at 30 m offsets on turns of 100 m radius
_ARC_STEP = 0.2  # grid of the arc-length table (m); linear interpolation: < 1 mm error
ARC_TABLE_PAD_M = 100.0  # the table extends this far beyond the road's sections


@dataclass(frozen=True, eq=False)
class Junctions:
    """Side streets: centre abscissa ``x`` (J,), half-width ``half_width`` and ``pavement`` (J,) as
    along-road distances, ``sides`` (J,2) bool (column 0 right, 1 left), ``length`` (J,) of the side street
    from the main road's kerb."""

    x: np.ndarray
    half_width: np.ndarray
    pavement: np.ndarray
    sides: np.ndarray
    length: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


@dataclass(frozen=True, eq=False)
class Road:
    """Centre line, ground height and cross-section (module docstring); arrays are knot tables."""

    heading_knot_x: np.ndarray  # (K,) knots of the piecewise-linear heading
    heading_knot: np.ndarray  # (K,) heading (rad) at the knots; constant beyond the ends
    height_x: np.ndarray  # (P,) start abscissa of each height piece (the first and last are straight grades)
    height_coef: np.ndarray  # (P,3) a, b, q of h = a + b u + q u^2 on piece i
    section_x: np.ndarray  # (S+1,) section boundaries (junction centres, plus the world's ends)
    section_fill: np.ndarray  # (S,2) ground material beyond the pavement, right / left
    section_lanes: np.ndarray  # (S,) lanes per direction
    width_x: np.ndarray  # knots of the piecewise-linear half-width / pavement profiles
    half_width_at_knots: np.ndarray
    pavement_at_knots: np.ndarray  # (knots, 2) right / left
    junctions: Junctions
    kerb_height: float
    lane_width: float

    # ---- centre line ---------------------------------------------------------------------------

    @cached_property
    def _centre_pieces(self) -> tuple[np.ndarray, ...]:
        """Per piece (the one before the first knot, one between each pair of knots, the one after the
        last): origin abscissa, heading, centre ``c``, ``ln cos(heading)`` and ``tan(heading)`` at the
        origin, heading rate ``k``."""
        kx, kth = self.heading_knot_x, self.heading_knot
        rate = np.diff(kth) / np.diff(kx)
        c = np.concatenate([[0.0], np.cumsum(_tan_integral(kth[:-1], kth[1:], np.diff(kx)))])
        th0 = np.concatenate([[kth[0]], kth])
        return (np.concatenate([[kx[0]], kx]), th0, np.concatenate([[c[0]], c]), np.log(np.cos(th0)), np.tan(th0),
                np.concatenate([[0.0], rate, [0.0]]))

    def centre(self, x):
        """``(heading, c, c', c'')`` at abscissae ``x``: ``c = c_i + (ln cos th_i - ln cos th) / k`` on a turn,
        ``c_i + tan(th_i) u`` on a straight; ``c' = tan th``; ``c'' = k / cos^2 th``."""
        x = np.asarray(x, dtype=np.float64)
        i = np.searchsorted(self.heading_knot_x, x, side="right")
        origin, th0, c0, log_cos0, tan0, rate = (a[i] for a in self._centre_pieces)
        u = x - origin
        th = th0 + rate * u
        cos_th = np.cos(th)
        straight = rate == 0.0
        turn = (log_cos0 - np.log(cos_th)) / np.where(straight, 1.0, rate)
        return th, c0 + np.where(straight, tan0 * u, turn), np.sin(th) / cos_th, rate / (cos_th * cos_th)

    def heading(self, x):
        x = np.asarray(x, dtype=np.float64)
        i = np.searchsorted(self.heading_knot_x, x, side="right")
        origin, th0, _, _, _, rate = self._centre_pieces
        return th0[i] + rate[i] * (x - origin[i])

    def centre_y(self, x):
        return self.centre(x)[1]

    def centre_dy_dx(self, x):
        return np.tan(self.heading(x))

    def place(self, x, d):
        """World (X, Y) of the point at abscissa ``x`` and offset ``d``."""
        th, c, _, _ = self.centre(x)
        return np.asarray(x) - d * np.sin(th), c + d * np.cos(th)

    def local(self, px, py):
        """``(x, d)`` of world points: foot of the perpendicular on the centre line and signed offset."""
        px, py = np.broadcast_arrays(np.asarray(px, dtype=np.float64), np.asarray(py, dtype=np.float64))
        shape = px.shape
        px, py = px.ravel(), py.ravel()
        x = px.copy()
        todo = np.arange(len(x))
        for _ in range(_NEWTON_STEPS):
            # stationary point of |P - (x, c(x))|^2: g = (x - X) - (Y - c) c' = 0; exact in one step on a
            # straight, so points whose step vanishes are done
            _, c, s1, s2 = self.centre(x[todo])
            g = (x[todo] - px[todo]) - (py[todo] - c) * s1
            dg = 1.0 + s1 * s1 - (py[todo] - c) * s2
            step = g / np.where(np.abs(dg) < 1e-6, 1e-6, dg)
            x[todo] -= step
            todo = todo[np.abs(step) > 1e-9]
            if todo.size == 0:
                break
        th, c, _, _ = self.centre(x)
        d = -(px - x) * np.sin(th) + (py - c) * np.cos(th)
        return x.reshape(shape), d.reshape(shape)

    def lateral_offset(self, px, py):
        """Signed offset of world points from the centre line (left positive)."""
        return self.local(px, py)[1]

    @cached_property
    def _arc_table(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = float(self.section_x[0]) - ARC_TABLE_PAD_M, float(self.section_x[-1]) + ARC_TABLE_PAD_M
        xs = np.arange(lo, hi + _ARC_STEP, _ARC_STEP)
        ds = 1.0 / np.cos(self.heading(xs))
        arc = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * _ARC_STEP)])
        return xs, arc - np.interp(0.0, xs, arc)

    def arc(self, x):
        """Arc length of the centre line from ``x = 0`` (negative before it)."""
        xs, arc = self._arc_table
        return np.interp(x, xs, arc)

    def x_at_arc(self, s):
        xs, arc = self._arc_table
        return np.interp(s, arc, xs)

    # ---- ground height -------------------------------------------------------------------------

    def _height_piece(self, px):
        px = np.asarray(px, dtype=np.float64)
        i = np.maximum(np.searchsorted(self.height_x, px, side="right") - 1, 0)
        coef = self.height_coef[i]
        return coef[..., 0], coef[..., 1], coef[..., 2], px - self.height_x[i]

    def height(self, px):
        """Ground (carriageway) height ``h`` at world ``X``."""
        a, b, q, u = self._height_piece(px)
        return a + b * u + q * u * u

    def grade(self, px):
        """``dh/dX``."""
        _, b, q, u = self._height_piece(px)
        return b + 2 * q * u

    # ---- cross-section -------------------------------------------------------------------------

    def half_width(self, x):
        """Carriageway half-width (kerb line offset) at abscissa ``x``."""
        return np.interp(x, self.width_x, self.half_width_at_knots)

    def pavement(self, x, left):
        """Pavement width at abscissa ``x`` on the left (``left`` True) or right side."""
        right_w = np.interp(x, self.width_x, self.pavement_at_knots[:, 0])
        left_w = np.interp(x, self.width_x, self.pavement_at_knots[:, 1])
        return np.where(left, left_w, right_w)

    def section_index(self, x):
        return np.clip(np.searchsorted(self.section_x, x, side="right") - 1, 0, len(self.section_x) - 2)

    def edge_line_offset(self, x):
        """Offset of the painted line between the outer lane and the parking strip / gutter."""
        return self.section_lanes[self.section_index(x)] * self.lane_width

    def _nearest_junction(self, x):
        jx = self.junctions.x
        if len(jx) == 1:
            return np.zeros(np.shape(x), dtype=np.int64)
        i = np.clip(np.searchsorted(jx, x), 1, len(jx) - 1)
        left_closer = np.abs(x - jx[i - 1]) <= np.abs(x - jx[i])
        return np.where(left_closer, i - 1, i)

    def ground_at(self, px, py):
        """``(raised, material)`` of the ground at world points: raised = pavement level (h + kerb)."""
        x, d = self.local(px, py)
        ad = np.abs(d)
        left = d > 0
        w = self.half_width(x)
        on_carriageway = ad < w
        beyond = ~on_carriageway
        pave_edge = w + self.pavement(x, left)
        on_pavement = beyond & (ad < pave_edge)
        if len(self.junctions):
            j = self._nearest_junction(x)
            jn = self.junctions
            cos_th = np.cos(self.heading(jn.x[j]))
            along = np.abs(x - jn.x[j]) / cos_th  # along-road distance to the side street's centre line
            has = beyond & jn.sides[j, left.astype(int)] & (ad < w + jn.length[j])
            side_carriageway = has & (along < jn.half_width[j])
            on_carriageway = on_carriageway | side_carriageway
            on_pavement = (on_pavement | (has & (along < jn.half_width[j] + jn.pavement[j]))) & ~on_carriageway
        fill = self.section_fill[self.section_index(x), left.astype(int)]
        material = np.where(on_carriageway, ASPHALT, np.where(on_pavement, PAVEMENT, fill))
        return ~on_carriageway, material

    def ground_z(self, px, py):
        """Height of the ground surface at world points (kerb-raised off the carriageway)."""
        raised, _ = self.ground_at(px, py)
        return self.height(px) + self.kerb_height * raised

    def ground_normal(self, px):
        """Unit upward normal of the ground at world ``X`` (h depends on X only)."""
        g = self.grade(px)
        n = np.stack([-g, np.zeros_like(g), np.ones_like(g)], -1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _tan_integral(th0, th1, length):
    """``int_0^L tan(th0 + (th1 - th0) u / L) du`` (closed form; ``tan(th0) L`` on a straight)."""
    th0, th1, length = (np.asarray(v, dtype=np.float64) for v in (th0, th1, length))
    dth = th1 - th0
    straight = np.abs(dth) < 1e-12
    curved = (np.log(np.cos(th0)) - np.log(np.cos(th1))) * length / np.where(straight, 1.0, dth)
    return np.where(straight, np.tan(th0) * length, curved)


def first_height_crossing(road: Road, origin: np.ndarray, dirs: np.ndarray, level, t_max: float):
    """Smallest ``t`` in ``(eps, t_max]`` where the ray ``origin + t dirs`` meets ``z = h(X) + level``
    (``inf`` where it does not), exact: on each height piece ``i`` the condition is the quadratic
    ``oz + t dz - level - (a + b u + q u^2) = 0`` with ``u = ox - X_i + t dx``, solved in closed form, and
    a root counts if its ``u`` lies on the piece.  ``origin`` is (3,) or per ray (N,3), ``dirs`` (N,3).
    ``level`` may be a tuple of levels: then one array per level (one pass over the pieces)."""
    levels = tuple(level) if isinstance(level, (tuple, list)) else (level,)
    o = np.broadcast_to(np.asarray(origin, dtype=np.float64), dirs.shape)
    dv = np.asarray(dirs, dtype=np.float64)
    ox, oz, dx, dz = o[:, 0], o[:, 2], dv[:, 0], dv[:, 2]
    best = [np.full(len(dv), np.inf) for _ in levels]
    starts = road.height_x
    ends = np.append(starts[1:], np.inf)
    starts = np.where(np.arange(len(starts)) == 0, -np.inf, starts)
    x_far = ox + t_max * dx
    ray_lo, ray_hi = np.minimum(ox, x_far), np.maximum(ox, x_far)
    reach_lo, reach_hi = float(ray_lo.min(initial=np.inf)), float(ray_hi.max(initial=-np.inf))
    for i in np.flatnonzero((ends >= reach_lo) & (starts <= reach_hi)):
        idx = np.flatnonzero((ray_hi >= starts[i]) & (ray_lo <= ends[i]))  # rays whose reach spans the piece
        a, b, q = road.height_coef[i]
        u0, dxi = ox[idx] - road.height_x[i], dx[idx]
        qa = -q * dxi * dxi
        qb = dz[idx] - dxi * (b + 2 * q * u0)
        above = oz[idx] - (a + b * u0 + q * u0 * u0)
        u_lo, u_hi = starts[i] - road.height_x[i], ends[i] - road.height_x[i]
        for lv, out in zip(levels, best):
            for t in _quadratic_roots(qa, qb, above - lv):
                u = u0 + t * dxi
                ok = (t > 1e-4) & (t <= t_max) & (u >= u_lo) & (u <= u_hi) & (t < out[idx])
                out[idx[ok]] = t[ok]
    return tuple(best) if isinstance(level, (tuple, list)) else best[0]


def _quadratic_roots(qa, qb, qc):
    """Both real roots of ``qa t^2 + qb t + qc = 0`` (NaN where none), numerically stable; the linear
    case (``qa = 0``) gives ``-qc / qb`` twice."""
    with np.errstate(divide="ignore", invalid="ignore"):
        linear = np.abs(qa) < 1e-12
        disc = qb * qb - 4 * qa * qc
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        qq = -0.5 * (qb + np.where(qb >= 0, sq, -sq))
        r1 = np.where(linear, -qc / qb, qq / qa)
        r2 = np.where(linear, -qc / qb, qc / qq)
    return r1, r2

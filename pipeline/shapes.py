"""Exact geometry of the particle shapes: regular polygons, super-ellipses and disks.

Conventions (DESIGN.md): every particle has the area ``pi d_eq^2 / 4``; a pose is a centre
``(x, y)`` and a counter-clockwise angle. Shape methods work in the *particle frame*
(``u, v`` = offset from the centre rotated by ``-angle``) or take the angle explicitly, and
receive the array namespace ``xp`` (NumPy or CuPy) so one code path serves CPU and GPU.

All shapes here are convex and, apart from odd polygons, centrally symmetric. Each provides

- ``area``, ``perimeter``, ``roundness`` (perimeter of the equal-area circle over the
  perimeter, paper Table 6), ``circumradius`` and ``inradius``;
- ``contains_local(xp, u, v)``: exact, overflow-free inside test;
- ``support_local(xp, nx, ny)``: support function ``h(n) = max_{p in K} p.n``;
- ``chord(xp, dy, angle)``: the x-interval where the horizontal line at height ``dy``
  (relative to the centre) crosses the rotated particle; the raster kernels fill pixel spans
  from it instead of testing every pixel of a bounding box;
- ``polygon(n, mode)``: a polygonization (exact vertices for polygons) with an error bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import integrate, special

from .errors import InvalidParameter

__all__ = ["Shape", "RegularPolygon", "SuperEllipse", "Disk", "make_shape", "SHAPES"]


def _check_positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(name, value, "must be a number") from None
    if not math.isfinite(v) or v <= 0:
        raise InvalidParameter(name, value, "must be a finite number > 0")
    return v


class Shape:
    """Base class of the particle shapes (do not instantiate).

    Subclasses are frozen dataclasses with a ``d_eq`` field (equivalent diameter).
    """

    d_eq: float
    family = "shape"

    def __post_init__(self):
        object.__setattr__(self, "d_eq", _check_positive("d_eq", self.d_eq))

    # --- derived scalars --------------------------------------------------------------
    @property
    def area(self) -> float:
        """Particle area ``pi d_eq^2 / 4`` (box units squared)."""
        return math.pi * self.d_eq**2 / 4.0

    @property
    def roundness(self) -> float:
        """Perimeter of the equal-area circle over the particle perimeter (1 for a disk)."""
        return math.pi * self.d_eq / self.perimeter

    @property
    def specific_perimeter(self) -> float:
        """Perimeter over area of one particle (1/length)."""
        return self.perimeter / self.area

    @property
    def params(self) -> dict:
        """The store's shape columns: ``sides`` (0 unless polygon), ``kappa``, ``m``."""
        raise NotImplementedError

    @property
    def label(self) -> str:
        raise NotImplementedError

    # --- world-frame helpers ------------------------------------------------------------
    def contains(self, xp, dx, dy, angle):
        """Inside test for world-frame offsets ``(dx, dy)`` from the centre.

        Parameters
        ----------
        xp : module
            Array namespace.
        dx, dy : array
            Offsets from the particle centre (box units), broadcastable with ``angle``.
        angle : array or float
            Particle angle (radians, counter-clockwise).

        Returns
        -------
        array of bool
        """
        c, s = xp.cos(angle), xp.sin(angle)
        return self.contains_local(xp, c * dx + s * dy, -s * dx + c * dy)

    def support(self, xp, nx, ny, angle):
        """Support function in world directions ``(nx, ny)`` for particles at ``angle``."""
        c, s = xp.cos(angle), xp.sin(angle)
        return self.support_local(xp, c * nx + s * ny, -s * nx + c * ny)

    def half_extents(self, xp, angle):
        """Axis-aligned bounding box offsets ``(x_min, x_max, y_min, y_max)`` from the centre."""
        one = xp.ones_like(xp.asarray(angle, dtype=float))
        zero = 0.0 * one
        return (
            -self.support(xp, -one, zero, angle),
            self.support(xp, one, zero, angle),
            -self.support(xp, zero, -one, angle),
            self.support(xp, zero, one, angle),
        )

    def world_polygons(self, x, y, angle, n: int = 64, mode: str = "area") -> np.ndarray:
        """Polygon vertices of each particle in world coordinates (NumPy).

        Returns
        -------
        ndarray, shape (N, n_vertices, 2)
            Counter-clockwise vertices (not wrapped into the box).
        """
        poly = self.polygon(n, mode)
        x, y, angle = (np.asarray(a, dtype=float).reshape(-1, 1) for a in (x, y, angle))
        c, s = np.cos(angle), np.sin(angle)
        px = x + c * poly[:, 0] - s * poly[:, 1]
        py = y + s * poly[:, 0] + c * poly[:, 1]
        return np.stack([px, py], axis=-1)

    # --- to be provided ---------------------------------------------------------------
    @cached_property
    def perimeter(self) -> float:
        """Perimeter (box units)."""
        return self._perimeter()

    def _perimeter(self) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def contains_local(self, xp, u, v):  # pragma: no cover - abstract
        raise NotImplementedError

    def support_local(self, xp, nx, ny):  # pragma: no cover - abstract
        raise NotImplementedError

    def chord(self, xp, dy, angle):  # pragma: no cover - abstract
        raise NotImplementedError

    def polygon(self, n: int = 64, mode: str = "area") -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RegularPolygon(Shape):
    """Regular polygon with ``sides`` vertices and area ``pi d_eq^2/4``.

    The circumradius R solves ``(n/2) R^2 sin(2 pi/n) = area``; vertex k lies at angle
    ``angle + 2 pi k / n`` (so vertex 0 points along the particle's axis).
    """

    sides: int = 3
    d_eq: float = 5.0
    family = "polygon"

    def __post_init__(self):
        super().__post_init__()
        s = self.sides
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 3:
            raise InvalidParameter("sides", s, "must be an integer >= 3")
        object.__setattr__(self, "sides", int(s))

    def _perimeter(self) -> float:
        return 2.0 * self.sides * self.circumradius * math.sin(math.pi / self.sides)

    @property
    def circumradius(self) -> float:
        n = self.sides
        return math.sqrt(2.0 * self.area / (n * math.sin(2.0 * math.pi / n)))

    @property
    def inradius(self) -> float:
        return self.circumradius * math.cos(math.pi / self.sides)

    @property
    def params(self) -> dict:
        return {"shape": "polygon", "sides": self.sides, "kappa": math.nan, "m": math.nan}

    @property
    def label(self) -> str:
        names = {3: "triangle", 4: "square", 5: "pentagon", 6: "hexagon"}
        return names.get(self.sides, f"{self.sides}-gon")

    @cached_property
    def vertices_local(self) -> np.ndarray:
        """Exact vertices in the particle frame, counter-clockwise, shape (sides, 2)."""
        k = np.arange(self.sides)
        t = 2.0 * np.pi * k / self.sides
        return self.circumradius * np.stack([np.cos(t), np.sin(t)], axis=1)

    @cached_property
    def _edge_angles(self) -> np.ndarray:
        """Outward normal angle of edge k (between vertices k and k+1)."""
        return (2.0 * np.arange(self.sides) + 1.0) * np.pi / self.sides

    def contains_local(self, xp, u, v):
        r = self.inradius
        inside = None
        for phi in self._edge_angles:
            ok = u * math.cos(phi) + v * math.sin(phi) <= r
            inside = ok if inside is None else inside & ok
        return inside

    def support_local(self, xp, nx, ny):
        h = None
        for vx, vy in self.vertices_local:
            p = nx * vx + ny * vy
            h = p if h is None else xp.maximum(h, p)
        return h

    def chord(self, xp, dy, angle):
        """x-interval ``[lo, hi]`` of the horizontal line at height ``dy`` inside the polygon.

        Each edge k gives the half-plane ``t cos(angle+phi_k) + dy sin(angle+phi_k) <= r``
        on the line's abscissa t; intersecting them is exact and costs O(sides).

        Returns
        -------
        lo, hi : arrays broadcast from ``dy`` and ``angle``
            Empty chords have ``lo > hi``.
        """
        r = self.inradius
        big = 4.0 * self.circumradius
        lo = xp.full(xp.broadcast_shapes(xp.shape(dy), xp.shape(angle)), -big, dtype=float)
        hi = -lo
        for phi in self._edge_angles:
            c = xp.cos(angle + phi)
            s = xp.sin(angle + phi)
            rhs = r - s * dy
            # |c| tiny: the edge is horizontal, the constraint does not depend on t.
            flat = xp.abs(c) < 1e-12
            safe_c = xp.where(flat, 1.0, c)
            bound = rhs / safe_c
            hi = xp.where(~flat & (c > 0), xp.minimum(hi, bound), hi)
            lo = xp.where(~flat & (c < 0), xp.maximum(lo, bound), lo)
            lo = xp.where(flat & (rhs < 0), big, lo)
        return lo, hi

    def polygon(self, n: int = 64, mode: str = "area") -> np.ndarray:
        """The exact vertices (``n`` and ``mode`` are ignored: a polygon is its own)."""
        return self.vertices_local.copy()

    def polygon_error(self, n: int = 64, mode: str = "area") -> float:
        """Hausdorff distance of :meth:`polygon` to the shape: 0 (exact)."""
        return 0.0


# ---------------------------------------------------------------------------------------
def _superellipse_area_factor(m: float) -> float:
    """``Gamma(1+1/(2m))^2 / Gamma(1+1/m)`` so that area = 4 a b * factor (log-space)."""
    return math.exp(2.0 * special.gammaln(1.0 + 0.5 / m) - special.gammaln(1.0 + 1.0 / m))


@dataclass(frozen=True)
class SuperEllipse(Shape):
    """Super-ellipse ``|u/a|^(2m) + |v/b|^(2m) <= 1`` with ``a = kappa b``, area ``pi d_eq^2/4``.

    ``m = 1`` is an ellipse, ``m = 0.5`` a rhombus, ``m -> inf`` a rectangle.
    """

    kappa: float = 1.0
    m: float = 1.0
    d_eq: float = 5.0
    family = "superellipse"

    def __post_init__(self):
        super().__post_init__()
        k = _check_positive("kappa", self.kappa)
        if k < 1.0:
            raise InvalidParameter(
                "kappa", self.kappa, "must be >= 1 (a = kappa b is the long axis)"
            )
        m = _check_positive("m", self.m)
        if m < 0.5:
            raise InvalidParameter("m", self.m, "must be >= 0.5 (smaller m is not convex)")
        if m > 1e4:
            raise InvalidParameter("m", self.m, "must be <= 10000")
        object.__setattr__(self, "kappa", k)
        object.__setattr__(self, "m", m)

    # semi-axes from area = 4 a b G, a = kappa b
    @property
    def b(self) -> float:
        return math.sqrt(self.area / (4.0 * self.kappa * _superellipse_area_factor(self.m)))

    @property
    def a(self) -> float:
        return self.kappa * self.b

    @property
    def gamma_area(self) -> float:
        """Area from the Gamma formula ``4ab Gamma(1+1/2m)^2/Gamma(1+1/m)`` (check value)."""
        return 4.0 * self.a * self.b * _superellipse_area_factor(self.m)

    @cached_property
    def circumradius(self) -> float:
        """Largest distance from the centre to the boundary, ``max_n h(n)`` (+1e-9 margin)."""
        return float(self._support_extremes()[1]) * (1.0 + 1e-9)

    @cached_property
    def inradius(self) -> float:
        """Radius of the largest centred disk inside, ``min_n h(n)`` (-1e-9 margin)."""
        return float(self._support_extremes()[0]) * (1.0 - 1e-9)

    def _support_extremes(self):
        # h is smooth in the normal angle, so a dense scan is accurate to ~R 1e-10; the quarter
        # suffices by the symmetry of the super-ellipse.
        if self.m == 0.5:  # rhombus: h = max(a|n1|, b|n2|) has its minimum at a kink
            return self.a * self.b / math.hypot(self.a, self.b), self.a
        psi = np.linspace(0.0, np.pi / 2, 200001)
        h = self.support_local(np, np.cos(psi), np.sin(psi))
        return h.min(), h.max()

    @property
    def params(self) -> dict:
        return {"shape": "superellipse", "sides": 0, "kappa": self.kappa, "m": self.m}

    @property
    def label(self) -> str:
        return f"superellipse k={self.kappa:g} m={self.m:g}"

    @property
    def _q(self) -> float:
        """Dual exponent of 2m: ``1/(2m) + 1/q = 1`` (inf for the rhombus m = 0.5)."""
        return math.inf if self.m == 0.5 else 2.0 * self.m / (2.0 * self.m - 1.0)

    def _ring(self, n: int) -> np.ndarray:
        """``4 ceil(n/4)`` boundary points, counter-clockwise from (a, 0), shape (k, 2).

        The first quadrant uses ``(a cos(t)^(1/m), b sin(t)^(1/m))`` with the cosine and sine
        written as sines of reduced angles, so the axis points are exact (cos(pi/2) is not 0 in
        floating point, and its 1/m-th power for m = 100 is 0.7); the other quadrants are the
        exact quarter-turns of the unit super-circle ``(U, V) -> (-V, U)``.
        """
        Q = max(1, -(-n // 4))
        k = np.arange(Q)
        e = 1.0 / self.m
        U = np.sin(0.5 * np.pi * (Q - k) / Q) ** e
        V = np.sin(0.5 * np.pi * k / Q) ** e
        quads = [(U, V), (-V, U), (-U, -V), (V, -U)]
        UV = np.concatenate([np.stack(q, axis=1) for q in quads])
        return UV * np.array([self.a, self.b])

    def _perimeter(self) -> float:
        """Perimeter by adaptive quadrature, split at the diagonal point.

        In the first quadrant the arc from (a, 0) to the point with u/a = v/b = 2^(-1/2m) is
        a graph over s = v/b in [0, c] with bounded slope, and likewise the other half over
        u/a, so both integrands are bounded and smooth for every m >= 0.5.
        """
        a, b, m = self.a, self.b, self.m
        if m == 0.5:
            return 4.0 * math.hypot(a, b)
        if m == 1.0:
            if a == b:
                return 2.0 * math.pi * a
            return 4.0 * a * special.ellipe(1.0 - (b / a) ** 2)
        p = 2.0 * m
        c = 2.0 ** (-1.0 / p)

        def slope(s):
            return s ** (p - 1.0) * (1.0 - s**p) ** (1.0 / p - 1.0)

        def piece(along, across):
            f = lambda s: math.hypot(along, across * slope(s))  # noqa: E731
            pts = [c * (1.0 - 2.0**-k) for k in range(1, 12)]
            val, _ = integrate.quad(f, 0.0, c, points=pts, limit=400, epsabs=0.0, epsrel=1e-13)
            return val

        return 4.0 * (piece(b, a) + piece(a, b))

    def contains_local(self, xp, u, v):
        # Ratios above 1 are outside whatever m is; clipping them to 1 before the power keeps
        # every power in [0, 1], so nothing overflows for any m (float32 included).
        ua = xp.abs(u) * (1.0 / self.a)
        vb = xp.abs(v) * (1.0 / self.b)
        p = 2.0 * self.m
        f = xp.minimum(ua, 1.0) ** p + xp.minimum(vb, 1.0) ** p
        return (ua <= 1.0) & (vb <= 1.0) & (f <= 1.0)

    def support_local(self, xp, nx, ny):
        A = xp.abs(nx) * self.a
        B = xp.abs(ny) * self.b
        M = xp.maximum(A, B)
        if self.m == 0.5:
            return M
        q = self._q
        Ms = xp.where(M > 0, M, 1.0)
        return M * ((A / Ms) ** q + (B / Ms) ** q) ** (1.0 / q)

    def support_point_local(self, xp, nx, ny):
        """Boundary point with outward normal ``(nx, ny)`` (the gradient of the support)."""
        A = xp.abs(nx) * self.a
        B = xp.abs(ny) * self.b
        h = self.support_local(xp, nx, ny)
        h = xp.where(h > 0, h, 1.0)
        if self.m == 0.5:
            pa = xp.where(A >= B, 1.0, 0.0)
            pb = 1.0 - pa
        else:
            e = self._q - 1.0
            pa = xp.minimum(A / h, 1.0) ** e
            pb = xp.minimum(B / h, 1.0) ** e
        return self.a * xp.sign(nx) * pa, self.b * xp.sign(ny) * pb

    def chord(self, xp, dy, angle, iterations: int = 60):
        """x-interval of the horizontal line at height ``dy`` inside the rotated super-ellipse.

        The segment between the topmost and bottommost boundary points lies inside (convexity),
        so its point at height ``dy`` is inside the chord; both ends are then found by
        bisection on the exact inside test. 60 halvings of a bracket of width ``2R`` reach
        ``2R 2^-60``: below float64 resolution of the coordinates.

        Returns
        -------
        lo, hi : arrays
            Offsets from the centre along x; empty chords have ``lo > hi``.
        """
        c, s = xp.cos(angle), xp.sin(angle)
        # top point: local normal of the world normal (0, 1) is (sin, cos)
        tu, tv = self.support_point_local(xp, s, c)
        top_x = c * tu - s * tv
        top_y = s * tu + c * tv
        dy = dy + 0.0 * angle
        valid = xp.abs(dy) <= top_y
        x_in = xp.where(valid, top_x * dy / xp.where(top_y > 0, top_y, 1.0), 0.0)
        R = 1.01 * self.circumradius
        # the line's points in the particle frame: (u, v) = (u0, v0) + t (c, -s)
        u0, v0 = s * dy, c * dy
        ends = []
        for sign in (-1.0, 1.0):
            t_in = x_in  # inside
            t_out = x_in + sign * 2.0 * R  # outside
            for _ in range(iterations):
                mid = 0.5 * (t_in + t_out)
                ok = self.contains_local(xp, u0 + c * mid, v0 - s * mid)
                t_in = xp.where(ok, mid, t_in)
                t_out = xp.where(ok, t_out, mid)
            ends.append(t_in)
        lo, hi = ends
        big = 4.0 * R
        lo = xp.where(valid, lo, big)
        hi = xp.where(valid, hi, -big)
        return lo, hi

    # --- polygonization -----------------------------------------------------------------
    def polygon(self, n: int = 64, mode: str = "area") -> np.ndarray:
        """Convex polygon approximating the super-ellipse, counter-clockwise, shape (k, 2).

        Parameters
        ----------
        n : int
            Number of boundary samples, rounded up to a multiple of 4 (vertices; fewer after
            merging collinear ones, e.g. 4 for the rhombus m = 0.5).
        mode : {"area", "inscribed", "circumscribed"}
            ``inscribed``: vertices on the boundary (polygon inside the shape);
            ``circumscribed``: supporting lines at the inscribed edges' normals (contains the
            shape); ``area``: the inscribed polygon scaled about the centre to the exact area.
        """
        if n < 4:
            raise InvalidParameter("n", n, "must be >= 4 vertices")
        pts = _dedupe_convex(self._ring(n))
        if mode == "inscribed":
            return pts
        if mode == "area":
            return pts * math.sqrt(self.area / _shoelace(pts))
        if mode == "circumscribed":
            e = np.roll(pts, -1, axis=0) - pts
            nrm = np.stack([e[:, 1], -e[:, 0]], axis=1)
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            h = self.support_local(np, nrm[:, 0], nrm[:, 1])
            prev = np.roll(np.arange(len(nrm)), 1)
            # vertex k = intersection of supporting lines of edges k-1 and k
            A = np.stack([nrm[prev], nrm], axis=1)  # (k, 2, 2)
            rhs = np.stack([h[prev], h], axis=1)
            return np.linalg.solve(A, rhs[..., None])[..., 0]
        raise InvalidParameter("mode", mode, "must be 'area', 'inscribed' or 'circumscribed'")

    def polygon_error(self, n: int = 64, mode: str = "area") -> float:
        """Hausdorff distance between :meth:`polygon` and the true boundary (box units).

        Estimated on 64 boundary points per polygon vertex; the inscribed polygon's error is
        its largest sag, the circumscribed one's its largest corner gap.
        """
        poly = self.polygon(n, mode)
        return _hausdorff(poly, self._ring(64 * max(n, 64)))


@dataclass(frozen=True)
class Disk(SuperEllipse):
    """Disk of diameter ``d_eq`` (the super-ellipse kappa = 1, m = 1), with closed forms."""

    kappa: float = field(default=1.0, init=False)
    m: float = field(default=1.0, init=False)
    d_eq: float = 5.0
    family = "disk"

    @property
    def radius(self) -> float:
        return 0.5 * self.d_eq

    def _perimeter(self) -> float:
        return math.pi * self.d_eq

    @property
    def circumradius(self) -> float:
        return self.radius

    @property
    def inradius(self) -> float:
        return self.radius

    @property
    def params(self) -> dict:
        return {"shape": "disk", "sides": 0, "kappa": 1.0, "m": 1.0}

    @property
    def label(self) -> str:
        return "disk"

    def contains_local(self, xp, u, v):
        return u * u + v * v <= self.radius**2

    def chord(self, xp, dy, angle, iterations: int = 0):
        dy = dy + 0.0 * angle
        h2 = self.radius**2 - dy * dy
        half = xp.sqrt(xp.maximum(h2, 0.0))
        big = 4.0 * self.radius
        return xp.where(h2 >= 0, -half, big), xp.where(h2 >= 0, half, -big)


# ---------------------------------------------------------------------------------------
def _shoelace(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _dedupe_convex(p: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Drop repeated vertices and vertices on a straight edge (e.g. the rhombus m = 0.5)."""
    scale = np.abs(p).max()
    keep = []
    k = len(p)
    for i in range(k):
        a, b, c = p[i - 1], p[i], p[(i + 1) % k]
        ab, bc = b - a, c - b
        cross = ab[0] * bc[1] - ab[1] * bc[0]
        lab, lbc = np.linalg.norm(ab), np.linalg.norm(bc)
        # keep b if it is a distinct vertex where the boundary turns (sine of the turn > tol)
        if lab > tol * scale and lbc > tol * scale and cross > 1e-10 * lab * lbc:
            keep.append(i)
    return p[keep]


def _point_segment_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point (P, 2) to each segment a-b (S, 2) -> (P, S)."""
    ab = b - a
    ap = pts[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.hypot(d[..., 0], d[..., 1])


def _hausdorff(poly: np.ndarray, dense: np.ndarray) -> float:
    a, b = poly, np.roll(poly, -1, axis=0)
    d_curve_to_poly = _point_segment_distance(dense, a, b).min(axis=1).max()
    db = np.roll(dense, -1, axis=0)
    d_poly_to_curve = _point_segment_distance(poly, dense, db).min(axis=1).max()
    return float(max(d_curve_to_poly, d_poly_to_curve))


SHAPES = {"polygon": RegularPolygon, "superellipse": SuperEllipse, "disk": Disk}


def make_shape(family: str, d_eq: float = 5.0, **params) -> Shape:
    """Build a shape from its family name and parameters (the study file's form).

    Examples
    --------
    >>> make_shape("polygon", sides=5).label
    'pentagon'
    """
    try:
        cls = SHAPES[family]
    except KeyError:
        raise InvalidParameter("shape", family, f"must be one of {', '.join(SHAPES)}") from None
    return cls(d_eq=d_eq, **params)

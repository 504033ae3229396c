"""Reference values: the Boolean model's S1, S2, S3 and the exact S2 of a configuration.

Boolean model on the torus (fixed N, DESIGN.md). ``N`` congruent convex grains K of area A
with independent uniform centres in the periodic box ``[0, L)²`` and independent uniform
orientations. A point is in the matrix iff no grain covers it, and a grain covers one of the
points ``x_i`` iff its centre lies in ``∪_i (x_i - K)``. The grains being independent,

    φ_m = S1_m = (1 - A/L²)^N
    S2_mm(r) = (1 - (2A - γ̄(r))/L²)^N
    S3_mmm(a, b) = (1 - V̄3/L²)^N,   V̄3 = 3A - γ̄(|a|) - γ̄(|b|) - γ̄(|a-b|) + T̄(a, b)

with ``γ̄(r) = <|K ∩ (K + r e)|>`` the orientation-averaged set covariogram and
``T̄ = <|K ∩ (K + a) ∩ (K + b)|>`` (orientation of the grain, or equivalently of the
triangle, averaged). The particle phase follows by inclusion-exclusion:
``S2 = 1 - 2 φ_m + S2_mm`` and ``S3 = 1 - 3 φ_m + S2_mm(|a|) + S2_mm(|b|) + S2_mm(|a-b|)
- S3_mmm``. These hold for ``r <= L/2`` and grains smaller than ``L/4`` (no translate meets a
periodic image of another). As ``N, L → ∞`` at fixed ``N/L²`` they become the Poisson forms
``exp(-ρ(2A - γ̄))`` etc.; at finite N the far value of S2_mm is ``(1 - 2A/L²)^N``, which
differs from ``φ_m²`` by O(N A²/L⁴).

Small-r limit: ``γ̄(r) = A - P r/π + O(r²)`` (Cauchy), so
``S2'(0) = -N P (1 - A/L²)^(N-1) / (π L²) = -s/π`` with ``s`` the perimeter per unit area of
the union (each grain's perimeter survives where no other grain covers it).

Exact S2 of one configuration of non-overlapping particles: :func:`exact_s2`.

All functions work on the host (NumPy) and return float64 arrays.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidParameter
from .geometry import convex_overlap
from .shapes import Disk, RegularPolygon, Shape, SuperEllipse
from .theory_exact import exact_s2
from .theory_geometry import (
    chord_covariogram,
    clip_convex,
    disk_lens_area,
    disk_triple_area,
    polygon_area,
    regular_period,
)

__all__ = [
    "disk_covariogram",
    "covariogram",
    "directional_covariogram",
    "pair_overlap",
    "triple_overlap",
    "boolean_matrix_fraction",
    "boolean_s1",
    "boolean_s2",
    "boolean_s3",
    "boolean_specific_perimeter",
    "exact_s2",
]

DEFAULT_ANGLES = 512
#: Vertices of the area-preserving polygonization of super-ellipses with m != 1 (S3 only).
DEFAULT_VERTICES = 128


def _distances(name, r) -> np.ndarray:
    a = np.atleast_1d(np.asarray(r, dtype=np.float64)).reshape(-1)
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InvalidParameter(name, r, "must be finite distances >= 0")
    return a


def _check_shape(shape):
    if not isinstance(shape, Shape):
        raise InvalidParameter("shape", shape, "must be a pipeline shape")
    return shape


def _check_n(N, box):
    if isinstance(N, bool) or not float(N) == int(N) or int(N) < 0:
        raise InvalidParameter("N", N, "must be an integer >= 0 (number of grains)")
    b = float(box)
    if not math.isfinite(b) or b <= 0:
        raise InvalidParameter("box", box, "must be a finite number > 0")
    return int(N), b


def _is_ellipse(shape) -> bool:
    return isinstance(shape, SuperEllipse) and shape.m == 1.0


# ----------------------------------------------------------------------------- covariograms
def disk_covariogram(R: float, r):
    """Set covariogram of a disk of radius R: ``γ(r) = 2R² acos(r/2R) - (r/2) sqrt(4R² - r²)``.

    Parameters
    ----------
    R : float
        Radius (box units).
    r : array_like
        Distances (box units); ``γ = 0`` for ``r >= 2R``.

    Returns
    -------
    ndarray, same shape as r (area units)
    """
    return disk_lens_area(float(R), _distances("r", r))


def directional_covariogram(shape: Shape, r, psi, n_vertices: int = DEFAULT_VERTICES,
                            method: str = "auto"):
    """``γ(r e_ψ) = |K ∩ (K + r e_ψ)|`` for the particle at angle 0, shape (len psi, len r).

    ``method``: ``closed`` (disks; ellipses through the affine map ``K = M D``:
    ``γ_K(t) = det M · γ_D(|M⁻¹ t|)``), ``clip`` (convex polygon clipping,
    :func:`pipeline.geometry.convex_overlap`, exact vertices for polygons, ``n_vertices``
    area-preserving polygonization otherwise), ``chords`` (exact chords,
    :func:`pipeline.theory_geometry.chord_covariogram`), or ``auto``: closed for disks and
    ellipses, clip for polygons, chords for other super-ellipses.
    """
    r = _distances("r", r)
    psi = np.atleast_1d(np.asarray(psi, dtype=np.float64))
    if method == "auto":
        if isinstance(shape, Disk) or _is_ellipse(shape):
            method = "closed"
        elif isinstance(shape, RegularPolygon):
            method = "clip"
        else:
            method = "chords"
    if method == "closed":
        if isinstance(shape, Disk):
            return np.broadcast_to(disk_lens_area(shape.radius, r), (len(psi), len(r))).copy()
        if not _is_ellipse(shape):
            raise InvalidParameter("method", method, "closed form only for disks and ellipses")
        a, b = shape.a, shape.b
        q = r[None, :] * np.hypot(np.cos(psi)[:, None] / a, np.sin(psi)[:, None] / b)
        return a * b * disk_lens_area(1.0, q)
    if method == "chords":
        return chord_covariogram(shape, r, psi)
    if method != "clip":
        raise InvalidParameter("method", method, "must be auto, closed, clip or chords")
    poly = shape.polygon(n_vertices, "area")
    V = poly.shape[0]
    tx = (r[None, :] * np.cos(psi)[:, None]).reshape(-1)
    ty = (r[None, :] * np.sin(psi)[:, None]).reshape(-1)
    out = np.empty(tx.shape[0])
    chunk = max(1, 2_000_000 // (V * V))
    for s in range(0, tx.shape[0], chunk):
        B = min(chunk, tx.shape[0] - s)
        P = np.broadcast_to(poly, (B, V, 2))
        Q = P + np.stack([tx[s : s + B], ty[s : s + B]], axis=-1)[:, None, :]
        out[s : s + B] = convex_overlap(np, P, Q)[0]
    return out.reshape(len(psi), len(r))


def covariogram(shape: Shape, r, n_angles: int | None = None, method: str = "auto",
                n_vertices: int = DEFAULT_VERTICES):
    """Orientation-averaged set covariogram ``γ̄(r) = (1/2π) ∮ |K ∩ (K + r e_ψ)| dψ``.

    Parameters
    ----------
    shape : Shape
    r : array_like (K,)
        Distances (box units).
    n_angles : int, optional
        Midpoint-rule angles over one symmetry period of ψ (π/n for odd n-gons, 2π/n for
        even, π/2 for super-ellipses, :func:`pipeline.theory_geometry.regular_period`); the
        integrand is continuous with finitely many kinks, so the error is O(n_angles⁻²).
        Default 512, or 128 for the (bisection-bound) chords of general super-ellipses.
    method : {"auto", "closed", "clip", "chords"}
        See :func:`directional_covariogram`; disks always use the closed form.

    Returns
    -------
    ndarray (K,) float64 (area units). ``γ̄(0) = A`` and ``γ̄'(0) = -P/π``.
    """
    shape = _check_shape(shape)
    r = _distances("r", r)
    if isinstance(shape, Disk):
        return disk_lens_area(shape.radius, r)
    if method == "auto" and isinstance(shape, SuperEllipse) and not _is_ellipse(shape):
        method = "chords"
    if n_angles is None:
        n_angles = 128 if method == "chords" else DEFAULT_ANGLES
    period = regular_period(shape)
    psi = (np.arange(n_angles) + 0.5) * (period / n_angles)
    return directional_covariogram(shape, r, psi, n_vertices, method).mean(axis=0)


def _polygon_clip_area(poly, a, b=None):
    """``|K ∩ (K + a) [∩ (K + b)]|`` for a local polygon and translations (M, 2), by clipping."""
    V = poly.shape[0]
    out = np.empty(a.shape[0])
    chunk = max(1, 400_000 // V)
    for s in range(0, a.shape[0], chunk):
        B = min(chunk, a.shape[0] - s)
        base = np.broadcast_to(poly, (B, V, 2))
        P, cnt = clip_convex(np, base.copy(), np.full(B, V, dtype=np.int64),
                             base + a[s : s + B, None, :])
        if b is not None:
            P, cnt = clip_convex(np, P, cnt, base + b[s : s + B, None, :])
        out[s : s + B] = polygon_area(np, P, cnt)
    return out


def pair_overlap(shape: Shape, t, n_vertices: int = DEFAULT_VERTICES):
    """``γ(t) = |K ∩ (K + t)|`` for the particle at angle 0 and translations t (..., 2).

    Closed forms for disks and ellipses, exact clipping for polygons, the ``n_vertices``
    area-preserving polygonization for other super-ellipses.
    """
    t = np.asarray(t, dtype=np.float64)
    if isinstance(shape, Disk):
        return disk_lens_area(shape.radius, np.hypot(t[..., 0], t[..., 1]))
    if _is_ellipse(shape):
        q = np.hypot(t[..., 0] / shape.a, t[..., 1] / shape.b)
        return shape.a * shape.b * disk_lens_area(1.0, q)
    poly = shape.polygon(n_vertices, "area")
    return _polygon_clip_area(poly, t.reshape(-1, 2)).reshape(t.shape[:-1])


def triple_overlap(shape: Shape, a, b, n_vertices: int = DEFAULT_VERTICES):
    """``|K ∩ (K + a) ∩ (K + b)|`` for the particle at angle 0 and translations a, b (..., 2).

    Disks and ellipses in closed form (three-disk arcs, affine map ``K = M D``: the area is
    ``det M`` times that of unit disks at ``M⁻¹a, M⁻¹b``); polygons by two exact
    Sutherland-Hodgman clips; other super-ellipses through the ``n_vertices``
    area-preserving polygonization.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    if isinstance(shape, Disk):
        return disk_triple_area(shape.radius, a, b)
    if _is_ellipse(shape):
        s = np.array([1.0 / shape.a, 1.0 / shape.b])
        return shape.a * shape.b * disk_triple_area(1.0, a * s, b * s)
    poly = shape.polygon(n_vertices, "area")
    out = _polygon_clip_area(poly, a.reshape(-1, 2), b.reshape(-1, 2))
    return out.reshape(a.shape[:-1])


# ----------------------------------------------------------------------------- Boolean model
def boolean_matrix_fraction(shape: Shape, N: int, box: float) -> float:
    """Matrix fraction of the fixed-N Boolean model, ``φ_m = (1 - A/L²)^N``."""
    shape = _check_shape(shape)
    N, box = _check_n(N, box)
    return (1.0 - shape.area / box**2) ** N


def boolean_s1(shape: Shape, N: int, box: float, phase: str = "particle") -> float:
    """S1 of the fixed-N Boolean model: ``1 - (1 - A/L²)^N`` (particle) or ``φ_m``."""
    pm = boolean_matrix_fraction(shape, N, box)
    return 1.0 - pm if phase == "particle" else pm


def boolean_specific_perimeter(shape: Shape, N: int, box: float) -> float:
    """Perimeter of the union per unit area, ``s = N P (1 - A/L²)^(N-1) / L²`` (1/length).

    A boundary point of one grain is on the union's boundary iff none of the other N - 1
    grains covers it; then ``S2'(0) = -s/π``.
    """
    shape = _check_shape(shape)
    N, box = _check_n(N, box)
    return N * shape.perimeter * (1.0 - shape.area / box**2) ** max(N - 1, 0) / box**2


def _s2_mm(shape, gbar, N, box):
    return (1.0 - (2.0 * shape.area - gbar) / box**2) ** N


def boolean_s2(shape: Shape, r, N: int, box: float, phase: str = "particle",
               n_angles: int | None = None, method: str = "auto"):
    """Two-point function of the fixed-N Boolean model on the torus.

    ``S2_mm(r) = (1 - (2A - γ̄(r))/L²)^N``;  ``S2(r) = 1 - 2 φ_m + S2_mm(r)`` (particle).

    Parameters
    ----------
    shape : Shape
        The grain (convex, area A).
    r : array_like (K,)
        Distances (box units), ``<= box/2``.
    N : int
        Number of grains.
    box : float
        Side L of the periodic box.
    phase : {"particle", "matrix"}
    n_angles, method :
        Passed to :func:`covariogram`.

    Returns
    -------
    ndarray (K,) float64
    """
    shape = _check_shape(shape)
    N, box = _check_n(N, box)
    r = _distances("r", r)
    mm = _s2_mm(shape, covariogram(shape, r, n_angles, method), N, box)
    if phase == "matrix":
        return mm
    if phase != "particle":
        raise InvalidParameter("phase", phase, "must be particle or matrix")
    return 1.0 - 2.0 * boolean_matrix_fraction(shape, N, box) + mm


def boolean_s3(shape: Shape, r1, r2, theta_deg, N: int, box: float, phase: str = "particle",
               n_angles: int = 256, n_vertices: int = DEFAULT_VERTICES):
    """Three-point function of the fixed-N Boolean model on the torus.

    ``S3_mmm = (1 - V̄3/L²)^N`` with the orientation-averaged area of the union of three
    translates ``V̄3 = 3A - γ̄(r1) - γ̄(r2) - γ̄(r3) + T̄``, ``r3 = |a - b|``,
    ``a = r1 e_ψ``, ``b = r2 e_{ψ+θ}``, ``T̄ = <|K ∩ (K + a) ∩ (K + b)|>_ψ``;
    particle phase ``S3 = 1 - 3 φ_m + S2_mm(r1) + S2_mm(r2) + S2_mm(r3) - S3_mmm``.

    Parameters
    ----------
    shape : Shape
    r1, r2 : array_like
        Side lengths (box units).
    theta_deg : array_like
        Angle between the sides at the common vertex (degrees).
    N, box :
        Grains and box side.
    phase : {"particle", "matrix"}
    n_angles : int
        Triangle orientations ψ over [0, 2π) (midpoint rule): ``V̄3`` is the average of the
        exact union areas of the ``n_angles`` orientations (the S2_mm terms use γ̄ of
        :func:`covariogram`).
    n_vertices : int
        Polygonization of super-ellipses with m != 1.

    Returns
    -------
    ndarray (len r1, len r2, len theta)
    """
    shape = _check_shape(shape)
    N, box = _check_n(N, box)
    r1 = _distances("r1", r1)
    r2 = _distances("r2", r2)
    th = np.radians(np.atleast_1d(np.asarray(theta_deg, dtype=np.float64)))
    psi = (np.arange(n_angles) + 0.5) * (2.0 * np.pi / n_angles)
    A = shape.area
    ang_b = psi[None, None, None, :] + th[None, None, :, None]
    a = np.stack(np.broadcast_arrays(r1[:, None, None, None] * np.cos(psi),
                                     r1[:, None, None, None] * np.sin(psi)), axis=-1)
    b = np.stack([r2[None, :, None, None] * np.cos(ang_b),
                  r2[None, :, None, None] * np.sin(ang_b)], axis=-1)
    a, b = np.broadcast_arrays(a, b)                                    # (a, b, t, psi, 2)
    T = triple_overlap(shape, a, b, n_vertices)
    # the union of the three translates, orientation by orientation
    V3 = (3 * A - pair_overlap(shape, a, n_vertices) - pair_overlap(shape, b, n_vertices)
          - pair_overlap(shape, a - b, n_vertices) + T).mean(axis=-1)
    r3 = np.sqrt(np.maximum(r1[:, None, None] ** 2 + r2[None, :, None] ** 2
                            - 2 * r1[:, None, None] * r2[None, :, None] * np.cos(th), 0.0))
    g1 = covariogram(shape, r1, n_angles)[:, None, None]
    g2 = covariogram(shape, r2, n_angles)[None, :, None]
    g3 = covariogram(shape, r3.reshape(-1), n_angles).reshape(r3.shape)
    mmm = (1.0 - V3 / box**2) ** N
    if phase == "matrix":
        return mmm
    if phase != "particle":
        raise InvalidParameter("phase", phase, "must be particle or matrix")
    pm = boolean_matrix_fraction(shape, N, box)
    return (1.0 - 3.0 * pm + _s2_mm(shape, g1, N, box) + _s2_mm(shape, g2, N, box)
            + _s2_mm(shape, g3, N, box) - mmm)

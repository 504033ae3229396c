"""One-, two- and three-point correlation functions of a packing (paper §3, eqs. 15-20).

For the indicator ``I(x)`` of a phase (particle by default) of a periodic configuration,

    S1 = <I(x)>,   S2(r) = <I(x) I(x + r e)>,   S3(r1, r2, θ) = <I(x) I(x + r1 e) I(x + r2 e')>

with ``<.>`` the average over ``x`` in the box and over the orientation of ``e`` (``e'`` makes
the angle θ with ``e``). Two families of estimators are provided:

- ``fft`` (default): the periodic autocorrelation of the binary raster at ``resolution``
  pixels per ``d_eq`` (:func:`pipeline.raster.indicator`), evaluated at exactly the requested
  distances by an orientation average of an interpolant whose bias is removed (see
  :func:`s2`). S3 correlates ``I·I(· + r1 e)`` (exact, from re-rasterized shifted particles)
  with ``I`` for every third vertex at once.
- the paper's random sampling: ``lines`` for S2 and ``triangles`` for S3, with binomial
  standard errors (:mod:`pipeline.correlation_mc`).

Every kernel takes the array namespace from ``backend`` (NumPy or CuPy, one code path: only
``xp.*`` calls on device arrays) and returns NumPy arrays on the host.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import get_namespace, to_host
from .configuration import Packing
from .errors import InvalidParameter
from .raster import grid_size, indicator, row_fraction

__all__ = ["s1", "s2", "s3", "check_distances", "check_resolution", "MIN_INRADIUS_PIXELS"]

#: The raster must resolve the particle: its inradius must span at least this many pixels.
#: Below ~1.5 pixels thin particles (triangles, kappa = 5 ellipses at low resolution) lose
#: whole rows and the raster's S1 and S2 slope are off by tens of percent.
MIN_INRADIUS_PIXELS = 1.5
#: Largest raster side (pixels): a 16384^2 float64 grid is 2 GiB, an FFT needs several.
MAX_GRID = 16384

PHASES = ("particle", "matrix")
S1_METHODS = ("rows", "raster", "points")
S2_METHODS = ("fft", "lines")
S3_METHODS = ("fft", "triangles")


# ----------------------------------------------------------------------------- arguments
def _check_pack(pack) -> Packing:
    if not isinstance(pack, Packing):
        raise InvalidParameter("pack", type(pack).__name__, "must be a pipeline.Packing")
    return pack


def _check_choice(name: str, value, choices) -> str:
    if value not in choices:
        raise InvalidParameter(name, value, f"must be one of {', '.join(choices)}")
    return value


def check_distances(name: str, r, box: float, upper: float | None = None) -> np.ndarray:
    """Validate distances: finite, ``0 <= r <= box/2`` (or ``upper``); returns float64 (k,).

    Raises
    ------
    InvalidParameter
        Naming ``name`` for a negative, non-finite or too large distance, or an empty list.
    """
    try:
        a = np.atleast_1d(np.asarray(r, dtype=np.float64)).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidParameter(name, r, "must be a number or a list of numbers") from None
    limit = 0.5 * box if upper is None else upper
    if a.size == 0:
        raise InvalidParameter(name, r, "must hold at least one distance")
    if not np.all(np.isfinite(a)):
        raise InvalidParameter(name, r, "must be finite")
    if np.any(a < 0):
        raise InvalidParameter(name, float(a[a < 0][0]), "must be >= 0 (a distance)")
    if np.any(a > limit * (1 + 1e-12)):
        raise InvalidParameter(
            name, float(a[a > limit][0]), f"must be <= box/2 = {limit:g} (periodic box)"
        )
    return a


def check_resolution(shape, box: float, resolution) -> int:
    """Pixels per side for ``resolution`` pixels per ``d_eq``, refusing unresolved particles.

    The particle's inradius must span at least :data:`MIN_INRADIUS_PIXELS` pixels.

    Returns
    -------
    int
        Grid side ``n = round(box * resolution / d_eq)``.
    """
    try:
        res = float(resolution)
    except (TypeError, ValueError):
        raise InvalidParameter(
            "resolution", resolution, "must be a number of pixels per d_eq"
        ) from None
    if not math.isfinite(res) or res <= 0:
        raise InvalidParameter("resolution", resolution, "must be a finite number > 0")
    n = grid_size(box, shape.d_eq, res)
    h = box / n
    if shape.inradius < MIN_INRADIUS_PIXELS * h:
        need = MIN_INRADIUS_PIXELS * shape.d_eq / shape.inradius
        raise InvalidParameter(
            "resolution",
            resolution,
            f"too low to resolve the particle: its inradius {shape.inradius:.4g} spans "
            f"{shape.inradius / h:.2f} pixels, need >= {MIN_INRADIUS_PIXELS} "
            f"(resolution >= {need:.3g})",
        )
    if n > MAX_GRID:
        raise InvalidParameter(
            "resolution", resolution, f"gives a {n}^2 raster, more than {MAX_GRID}^2 pixels"
        )
    return n


def _rng(seed):
    """NumPy Generator from an int, SeedSequence, Generator or None (no global state)."""
    return np.random.default_rng(seed)


def _phase_image(xp, pack: Packing, n: int, phase: str, dx: float = 0.0, dy: float = 0.0):
    """float64 indicator (n, n) of ``phase`` at the pixel centres ``(i+.5, j+.5) h - (dx, dy)``.

    Shifting the particles by ``(+dx, +dy)`` is the same as sampling at ``p - (dx, dy)``;
    callers use it for exact off-lattice shifts (S3) and random sub-pixel offsets (errors).
    """
    img = indicator(xp, pack.shape, pack.x + dx, pack.y + dy, pack.angle, pack.box, n)
    if phase == "matrix":
        img = ~img
    return img.astype(xp.float64)


# ----------------------------------------------------------------------------- S1
def s1(
    pack: Packing,
    method: str = "rows",
    resolution: float | None = None,
    n_points: int = 1_000_000,
    seed=None,
    backend: str = "auto",
    phase: str = "particle",
) -> float:
    """One-point function ``S1 = <I(x)>``: the fraction of the box in ``phase``.

    Parameters
    ----------
    pack : Packing
    method : {"rows", "raster", "points"}
        ``rows``: exact union lengths on ``resolution`` horizontal lines per ``d_eq``
        (default 1000; error below 1e-6, :func:`pipeline.raster.row_fraction`).
        ``raster``: pixel fraction of the raster at ``resolution`` pixels per ``d_eq``
        (default 32); equals ``s2(pack, [0], resolution=...)``.
        ``points``: the paper's uniformly arrayed points: a ``k x k`` grid,
        ``k = ceil(sqrt(n_points))``, at a random offset drawn from ``seed``; exact point test.
    backend : {"auto", "numpy", "cupy"}
    phase : {"particle", "matrix"}

    Returns
    -------
    float
    """
    pack = _check_pack(pack)
    _check_choice("method", method, S1_METHODS)
    _check_choice("phase", phase, PHASES)
    xp = get_namespace(backend)
    shape, box = pack.shape, pack.box
    if pack.n_particles == 0:
        value = 0.0
    elif method == "rows":
        res = 1000.0 if resolution is None else resolution
        n_rows = grid_size(box, shape.d_eq, res)
        value = row_fraction(xp, shape, pack.x, pack.y, pack.angle, box, n_rows)
    elif method == "raster":
        n = check_resolution(shape, box, 32 if resolution is None else resolution)
        value = float(to_host(_phase_image(xp, pack, n, "particle").mean()))
    else:
        from .correlation_mc import arrayed_points, inside  # noqa: PLC0415

        n_points = _check_count("n_points", n_points)
        px, py = arrayed_points(xp, _rng(seed), n_points, box)
        value = float(to_host(inside(xp, pack, px, py, "particle").mean()))
    return float(value) if phase == "particle" else 1.0 - float(value)


def _check_count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)):
        raise InvalidParameter(name, value, "must be a positive integer")
    if not value >= 1 or value != int(value):
        raise InvalidParameter(name, value, "must be a positive integer")
    return int(value)


# ----------------------------------------------------------------------------- FFT kernels
def autocorrelation(xp, img):
    """Periodic autocorrelation ``C(v) = (1/n^2) Σ_p I(p) I(p + v)`` of an image (n0, n1).

    ``C[j, i]`` is the lag ``(i, j)`` pixels (x, y), exact on the lattice (Wiener-Khinchin).
    """
    F = xp.fft.rfft2(img)
    C = xp.fft.irfft2(F * xp.conj(F), s=img.shape) / (img.shape[0] * img.shape[1])
    # lag 0 directly (for a binary image the exact pixel fraction), free of FFT rounding
    C[0, 0] = (img * img).mean()
    return C


def cross_correlation(xp, t_img, F_img):
    """``U(w) = (1/n^2) Σ_p T(p) I(p + w)`` for a stack ``t_img`` (..., n0, n1).

    ``F_img`` is ``rfft2(I)``; ``U[..., j, i]`` is the lag ``w = (i, j)`` pixels.
    """
    n0, n1 = t_img.shape[-2:]
    FT = xp.fft.rfft2(t_img, axes=(-2, -1))
    return xp.fft.irfft2(xp.conj(FT) * F_img, s=(n0, n1), axes=(-2, -1)) / (n0 * n1)


def _gather(xp, C, i, j):
    """``C`` at integer lags (i, j) of any sign (periodic); C is (..., n0, n1), i/j broadcast."""
    n0, n1 = C.shape[-2:]
    flat = (j % n0) * n1 + (i % n1)
    if C.ndim == 2:
        return C.reshape(-1)[flat]
    # a stack (B, n0, n1) with queries (B, ...): gather row by row
    lead = C.shape[0]
    idx = flat.reshape(lead, -1)
    return xp.take_along_axis(C.reshape(lead, n0 * n1), idx, axis=1).reshape(flat.shape)


def interpolate(xp, C, px, py, model=None):
    """Bilinear interpolation of the periodic lattice function ``C`` at lags ``(px, py)``.

    ``model(dx, dy)`` is an optional known function (same units: pixels) that is subtracted at
    the four lattice corners and added back exactly at ``(px, py)``:
    ``est = bilinear(C - model) + model``. It carries the non-smooth part of ``C`` (the cone
    at a kink), so that only a smooth remainder is interpolated.

    Parameters
    ----------
    C : array (..., n0, n1)
        Lattice values, ``C[..., j, i]`` at lag ``(i, j)``.
    px, py : arrays (..., K)
        Query lags in pixels (any real values; periodic).
    model : callable, optional

    Returns
    -------
    array (..., K)
    """
    fx, fy = xp.floor(px), xp.floor(py)
    tx, ty = px - fx, py - fy
    i0, j0 = fx.astype(xp.int64), fy.astype(xp.int64)
    out = 0.0
    for di, dj in ((0, 0), (1, 0), (0, 1), (1, 1)):
        w = (tx if di else 1.0 - tx) * (ty if dj else 1.0 - ty)
        v = _gather(xp, C, i0 + di, j0 + dj)
        if model is not None:
            v = v - model(fx + di, fy + dj)
        out = out + w * v
    if model is not None:
        out = out + model(px, py)
    return out


def cone_slope(xp, C):
    """Slope (per pixel) of the cone of ``C`` at lag 0 from its 8 nearest lattice neighbours.

    ``C(v) ≈ C(0) - c |v|`` near the origin (the kink of any S2 or S3 at coinciding points);
    ``c = ((C0 - <C>_axes) + (C0 - <C>_diagonals)/√2) / 2``. The curvature term biases c by
    O(h/d_eq) relative (a few per cent), which only enters the cone correction at second order.
    """
    C0 = C[..., 0, 0]
    ax = (C[..., 0, 1] + C[..., 1, 0] + C[..., 0, -1] + C[..., -1, 0]) / 4.0
    dg = (C[..., 1, 1] + C[..., 1, -1] + C[..., -1, 1] + C[..., -1, -1]) / 4.0
    return 0.5 * ((C0 - ax) + (C0 - dg) / math.sqrt(2.0))


def _catmull_rom(xp, nodes, q):
    """Cubic (Catmull-Rom) interpolation of ``nodes`` on 0, 1, 2, ... at ``q >= 0`` (C^1).

    Below the first node the profile is continued linearly (it starts with a cone).
    """
    ext = xp.concatenate([2 * nodes[:1] - nodes[1:2], nodes, 2 * nodes[-1:] - nodes[-2:-1],
                          3 * nodes[-1:] - 2 * nodes[-2:-1]])
    k = xp.clip(xp.floor(q).astype(xp.int64), 0, nodes.shape[0] - 2)
    t = q - k
    p0, p1, p2, p3 = ext[k], ext[k + 1], ext[k + 2], ext[k + 3]
    return 0.5 * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2
                  + (3 * p1 - p0 - 3 * p2 + p3) * t**3)


def default_half_angles(rho_max_px: float) -> int:
    """Angles on the half ring, ``max(64, 2π ρ_max)`` rounded up to a multiple of 8.

    Points ``π ρ / n ≤ 1/2`` pixel apart on the largest ring: the bilinear interpolant changes
    on the pixel scale, so this resolves it (and every smaller ring is sampled more densely).
    """
    return int(8 * math.ceil(max(64.0, 2.0 * math.pi * rho_max_px) / 8))


def ring_average(xp, C, rho_px, n_half: int | None = None):
    """Orientation average of an even lattice function at radii ``rho_px`` (pixels).

    ``S(ρ) = (1/π) ∫_0^π C(ρ cos ψ, ρ sin ψ) dψ`` (C even: the half circle suffices), by the
    midpoint rule on ``n_half`` angles of an interpolant whose bias is removed in two passes:

    1. bilinear interpolation after subtracting the cone ``-c|v|`` at the origin
       (:func:`cone_slope`): plain bilinear interpolation of a cone is biased by
       ``(h²/12) ∇²(-c|v|) = -c h²/(12 ρ)`` on a ring (about -6e-4 at ρ = 1.6 px), the
       subtracted cone is added back exactly;
    2. the ring averages of pass 1 on radii 0, 1, 2, ... px give an isotropic profile ``M(ρ)``
       (Catmull-Rom in ρ); the final estimate is ``bilinear(C - M(|v|)) + M(ρ)``. The residual
       ``C - M`` is the anisotropic part, whose Laplacian averages to zero on a ring, so the
       remaining bias is O(h⁴) (measured on a lattice-sampled Boolean S2: mean 1e-6, max 4e-5
       at the disk's r = 2R cusp, against 3e-5 / 6e-4 for plain bilinear).

    Parameters
    ----------
    C : array (n0, n1)
        Even lattice function (autocorrelation), ``C[j, i]`` at lag (i, j).
    rho_px : array (K,)
        Radii in pixels (``>= 0``), in namespace ``xp``.
    n_half : int, optional
        Angles on the half circle (default :func:`default_half_angles`).

    Returns
    -------
    array (K,)
    """
    rho_max = float(to_host(rho_px.max())) if rho_px.shape[0] else 0.0
    if n_half is None:
        n_half = default_half_angles(rho_max)
    psi = (xp.arange(n_half, dtype=xp.float64) + 0.5) * (math.pi / n_half)
    cs, sn = xp.cos(psi), xp.sin(psi)
    c = cone_slope(xp, C)

    def cone(dx, dy):
        return -c * xp.sqrt(dx * dx + dy * dy)

    # pass 1: the isotropic profile on integer radii up to rho_max + 4 (Catmull-Rom stencil of
    # the farthest bilinear corner, at distance <= rho + sqrt(2))
    nodes = xp.arange(int(math.ceil(rho_max)) + 5, dtype=xp.float64)
    prof = interpolate(xp, C, nodes[:, None] * cs, nodes[:, None] * sn, cone).mean(axis=1)

    def profile(dx, dy):
        return _catmull_rom(xp, prof, xp.sqrt(dx * dx + dy * dy))

    # pass 2, in blocks of radii to bound the (K, n_half) temporaries
    out = []
    block = max(1, 2_000_000 // n_half)
    for s in range(0, rho_px.shape[0], block):
        rr = rho_px[s : s + block, None]
        out.append(interpolate(xp, C, rr * cs, rr * sn, profile).mean(axis=1))
    out = xp.concatenate(out) if out else xp.zeros(0)
    # r = 0 is the lattice value itself (the interpolation would round it)
    return xp.where(rho_px == 0, C[0, 0], out)


def s2_fft(xp, pack: Packing, r: np.ndarray, resolution, phase: str = "particle",
           n_half: int | None = None, offset=(0.0, 0.0)):
    """FFT S2 of one raster (see :func:`s2`); returns an ``xp`` array (len r)."""
    n = check_resolution(pack.shape, pack.box, resolution)
    h = pack.box / n
    img = _phase_image(xp, pack, n, phase, *offset)
    C = autocorrelation(xp, img)
    return ring_average(xp, C, xp.asarray(r / h), n_half)


# ----------------------------------------------------------------------------- S2
def s2(
    pack: Packing,
    r,
    method: str = "fft",
    resolution: float = 32,
    n_lines: int = 100_000,
    seed=None,
    backend: str = "auto",
    return_error: bool = False,
    phase: str = "particle",
    n_angles: int | None = None,
    n_offsets: int = 4,
):
    """Two-point function ``S2(r) = (1/2π) ∮ dψ (1/|V|) ∫ I(x) I(x + r e_ψ) dx``.

    Parameters
    ----------
    pack : Packing
    r : array_like (K,)
        Distances (box units), ``0 <= r <= box/2``.
    method : {"fft", "lines"}
        ``fft``: periodic raster autocorrelation (below). ``lines``: the paper's random
        segments (:func:`pipeline.correlation_mc.s2_lines`): starts on a uniformly arrayed
        ``k x k`` grid (``k = ceil(sqrt(n_lines))``, random offset), a uniformly random
        direction per segment; S2 = mean of ``I(start) I(end)``.
    resolution : float
        Raster pixels per ``d_eq`` (``fft``); the inradius must span >= 1.5 pixels.
    n_lines : int
        Segments per distance (``lines``).
    seed : int, SeedSequence or Generator, optional
        Randomness of ``lines`` and of the sub-pixel offsets of ``fft`` with ``return_error``.
    backend : {"auto", "numpy", "cupy"}
    return_error : bool
        Also return standard errors. ``lines``: binomial ``sqrt(S2 (1 - S2) / n)``.
        ``fft``: the estimate becomes the mean over ``n_offsets`` rasters at independent
        uniform sub-pixel offsets, and the error their standard error of the mean.
    phase : {"particle", "matrix"}
    n_angles : int, optional
        ``fft``: angles on the half ring (default :func:`default_half_angles`).
    n_offsets : int
        ``fft`` with ``return_error``: rasters averaged.

    Returns
    -------
    ndarray (K,) float64, or (values, standard_errors)

    Notes
    -----
    FFT estimator. The raster ``I`` samples the phase at the pixel centres of an ``n x n``
    grid (``n = round(box resolution / d_eq)``, ``h = box/n``); ``C = irfft2(|rfft2(I)|²)/n²``
    is its periodic autocorrelation, ``C(v) = (1/n²) Σ_p I(p) I(p + v)`` on lattice lags v.
    **Unbiasedness**: ``C(v)`` is the midpoint rule of ``(1/|V|) ∫ I(x) I(x+v) dx``, and its
    average over a uniformly random translation of the grid is that integral exactly; S2 at
    an off-lattice ``r`` is a fixed linear combination of lattice values (the ring average of
    :func:`ring_average`), so its expectation is the same combination of the exact directional
    S2, which equals the exact ring average up to the interpolation bias. That bias is removed
    to O(h⁴) by subtracting the cone at the origin and then the isotropic profile before
    bilinear interpolation (:func:`ring_average`); what remains is the raster's lattice-count
    noise, of zero mean. ``r = 0`` gives ``C(0)``, the raster's phase fraction, exactly.
    The matrix phase uses the complementary raster (``S2_mm = 1 - 2φ + S2``).

    Measured against the exact clipped S2 (:func:`pipeline.theory.exact_s2`) of
    non-overlapping pentagons, triangles and κ = 2 ellipses (box 100, φ = 0.4, r <= 3 d_eq,
    32 px per d_eq): one raster, mean |error| 2e-5 to 1.8e-4 and max <= 2.2e-4, set by the
    raster's own fraction error at r = 0 (lattice-count noise: about 2.6 pixels per particle
    at 32 px per d_eq, so ~2.6·sqrt(N)/n²); the
    mean of 16 to 32 rasters at random sub-pixel offsets, mean |error| 5e-6 to 3e-5 (the
    estimator's bias bound). Cost at box 100, N = 254, 101 distances: 0.06 s on 2 CPU cores.
    """
    pack = _check_pack(pack)
    _check_choice("method", method, S2_METHODS)
    _check_choice("phase", phase, PHASES)
    r = check_distances("r", r, pack.box)
    xp = get_namespace(backend)
    if method == "lines":
        from .correlation_mc import s2_lines  # noqa: PLC0415

        n_lines = _check_count("n_lines", n_lines)
        val, err = s2_lines(xp, pack, r, n_lines, _rng(seed), phase)
    else:
        check_resolution(pack.shape, pack.box, resolution)
        if n_angles is not None:
            n_angles = _check_count("n_angles", n_angles)
        if not return_error:
            return to_host(s2_fft(xp, pack, r, resolution, phase, n_angles))
        n_offsets = _check_count("n_offsets", n_offsets)
        if n_offsets < 2:
            raise InvalidParameter("n_offsets", n_offsets, "must be >= 2 to estimate an error")
        h = pack.box / grid_size(pack.box, pack.shape.d_eq, resolution)
        u = _rng(seed).uniform(0.0, h, size=(n_offsets, 2))
        runs = xp.stack([s2_fft(xp, pack, r, resolution, phase, n_angles, tuple(o)) for o in u])
        val = runs.mean(axis=0)
        err = runs.std(axis=0, ddof=1) / math.sqrt(n_offsets)
    val, err = to_host(val), to_host(err)
    return (val, err) if return_error else val


# ----------------------------------------------------------------------------- S3
def s3(
    pack: Packing,
    r1,
    r2,
    theta,
    method: str = "fft",
    resolution: float = 32,
    n_triangles: int = 100_000,
    seed=None,
    backend: str = "auto",
    return_error: bool = False,
    phase: str = "particle",
    n_orientations: int = 64,
    batch: int = 8,
    n_offsets: int = 4,
):
    """Three-point function ``S3(r1, r2, θ) = <I(x) I(x + r1 e_ψ) I(x + r2 e_{ψ+θ})>``.

    The average runs over ``x`` and the triangle orientation ψ; θ (degrees, 0 to 180) is the
    angle between the sides r1 and r2 at their common vertex ``x``.

    Parameters
    ----------
    pack : Packing
    r1, r2 : array_like
        Side lengths (box units), ``0 <= r <= box/2``.
    theta : array_like
        Angles in degrees, ``0 <= θ <= 180``.
    method : {"fft", "triangles"}
        ``fft``: :func:`pipeline.correlation_fft3.s3_fft`; ``triangles``: the paper's random
        triangles (:func:`pipeline.correlation_mc.s3_triangles`).
    resolution : float
        Raster pixels per ``d_eq`` (``fft``).
    n_triangles : int
        Random triangles (``triangles``), shared by all (r1, r2, θ).
    seed : optional
        Randomness of ``triangles`` and of the sub-pixel offsets of ``fft`` with errors.
    backend : {"auto", "numpy", "cupy"}
    return_error : bool
        Also return standard errors. ``triangles``: binomial. ``fft``: as for :func:`s2`,
        the mean over ``n_offsets`` rasters at random sub-pixel offsets and its standard
        error (``n_offsets`` times the cost).
    phase : {"particle", "matrix"}
    n_orientations : int
        ``fft``: triangle orientations ψ averaged (even; default 64, see ``s3_fft``).
    batch : int
        ``fft``: orientations per FFT call.
    n_offsets : int
        ``fft`` with ``return_error``: rasters averaged.

    Returns
    -------
    ndarray (len r1, len r2, len theta) float64, or (values, standard_errors)
    """
    pack = _check_pack(pack)
    _check_choice("method", method, S3_METHODS)
    _check_choice("phase", phase, PHASES)
    r1 = check_distances("r1", r1, pack.box)
    r2 = check_distances("r2", r2, pack.box)
    try:
        th = np.atleast_1d(np.asarray(theta, dtype=np.float64)).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidParameter("theta", theta, "must be angles in degrees") from None
    if th.size == 0 or not np.all(np.isfinite(th)) or np.any(th < 0) or np.any(th > 180):
        raise InvalidParameter("theta", theta, "must be angles in degrees within [0, 180]")
    xp = get_namespace(backend)
    if method == "triangles":
        from .correlation_mc import s3_triangles  # noqa: PLC0415

        n_triangles = _check_count("n_triangles", n_triangles)
        val, err = s3_triangles(xp, pack, r1, r2, th, n_triangles, _rng(seed), phase)
        val, err = to_host(val), to_host(err)
        return (val, err) if return_error else val
    from .correlation_fft3 import s3_fft  # noqa: PLC0415

    n = check_resolution(pack.shape, pack.box, resolution)
    n_orientations = _check_count("n_orientations", n_orientations)
    if n_orientations % 2:
        raise InvalidParameter("n_orientations", n_orientations, "must be even")
    batch = _check_count("batch", batch)
    if not return_error:
        return to_host(s3_fft(xp, pack, n, r1, r2, th, phase, n_orientations, batch))
    n_offsets = _check_count("n_offsets", n_offsets)
    if n_offsets < 2:
        raise InvalidParameter("n_offsets", n_offsets, "must be >= 2 to estimate an error")
    u = _rng(seed).uniform(0.0, pack.box / n, size=(n_offsets, 2))
    runs = xp.stack([s3_fft(xp, pack, n, r1, r2, th, phase, n_orientations, batch, tuple(o))
                     for o in u])
    val = to_host(runs.mean(axis=0))
    err = to_host(runs.std(axis=0, ddof=1) / math.sqrt(n_offsets))
    return val, err

"""Packers: penetrable (Boolean model at an exact fraction) and impenetrable (the paper's DEM).

>>> import pipeline as pl
>>> p = pl.pack(pl.RegularPolygon(4), phi=0.3, box=30.0, seed=1, tolerance=1e-3)
>>> abs(p.phi - 0.3) <= 1e-3
True

``pack`` validates the request, resolves the options dataclass of the packing kind
(:class:`~pipeline.options.PenetrableOptions` or :class:`~pipeline.options.ImpenetrableOptions`:
unknown keys are refused by name), picks the array backend and draws every random number from
one host ``numpy.random.Generator`` seeded by ``seed``, so that the same seed on the same
backend gives identical poses.
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np

from ..backend import backend_name, get_namespace
from ..configuration import Packing
from ..errors import InvalidParameter
from ..options import ImpenetrableOptions, PenetrableOptions
from ..shapes import Shape
from .dem import dem_count, pack_impenetrable
from .limits import max_fraction
from .penetrable import boolean_count, pack_penetrable

__all__ = ["pack", "max_fraction", "boolean_count", "PACKINGS"]

PACKINGS = ("penetrable", "impenetrable")

#: option name -> (check, what is expected); applied to the options of either kind, by
#: pack() and by the study validator (so a study is refused before any case runs)
OPTION_CHECKS = {
    "max_attempts": (lambda v: v >= 1, "an integer >= 1"),
    "sweeps": (lambda v: v >= 0, "a number >= 0"),
    "window": (lambda v: 0 < v <= 1, "a number in (0, 1]"),
    "mix_window": (lambda v: v >= 0, "a number >= 0"),
    "rows_per_d_eq": (lambda v: v >= 4, "an integer >= 4"),
    "batch": (lambda v: v >= 1, "an integer >= 1"),
    "check_vertices": (lambda v: v >= 16, "an integer >= 16"),
    "chain_vertices": (lambda v: v >= 8, "an integer >= 8"),
    "max_proposals_per_update": (lambda v: v >= 1, "an integer >= 1"),
    "max_checks": (lambda v: v >= 1, "an integer >= 1"),
    "overlap": (lambda v: v in ("exact", "sampled"), "'exact' or 'sampled'"),
    "polygon_vertices": (lambda v: v >= 8, "an integer >= 8"),
    "sample_points": (lambda v: v >= 16, "an integer >= 16"),
    "k_n": (lambda v: v > 0, "a number > 0"),
    "k_t": (lambda v: v >= 0, "a number >= 0"),
    "gamma_n": (lambda v: v is None or v >= 0, "None or a number >= 0"),
    "gamma_t": (lambda v: v is None or v >= 0, "None or a number >= 0"),
    "damping": (lambda v: v >= 0, "a number >= 0"),
    "mu": (lambda v: v >= 0, "a number >= 0"),
    "dt": (lambda v: v is None or v > 0, "None or a number > 0"),
    "dt_fraction": (lambda v: 0 < v <= 0.15, "a number in (0, 0.15] (stability)"),
    "max_steps": (lambda v: v >= 0, "an integer >= 0"),
    "density": (lambda v: v > 0, "a number > 0"),
    "margin": (lambda v: 0 < v <= 0.05, "a number in (0, 0.05]"),
    "skin": (lambda v: v > 0, "a number > 0"),
    "check_every": (lambda v: v >= 1, "an integer >= 1"),
    "patience": (lambda v: v >= 1, "an integer >= 1"),
    "normal": (lambda v: v in ("auto", "centres", "area"), "'auto', 'centres' or 'area'"),
    "switch_after": (lambda v: v >= 1, "an integer >= 1"),
    "gpu_min_particles": (lambda v: v >= 0, "an integer >= 0"),
}


def _options(cls, given: dict):
    names = {f.name for f in fields(cls)}
    for key in given:
        if key not in names:
            raise InvalidParameter(
                key, given[key], f"is not an option of {cls.__name__} "
                f"(options: {', '.join(sorted(names))})")
    for key, value in given.items():
        check, expected = OPTION_CHECKS.get(key, (None, None))
        if check is None:
            continue
        try:
            good = check(value)
        except TypeError:
            good = False
        if not good:
            raise InvalidParameter(key, value, f"must be {expected}")
    return cls(**given)


def _number(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(name, value, "must be a number") from None
    if not math.isfinite(v):
        raise InvalidParameter(name, value, "must be finite")
    return v


def _dispatch(xp, n: int, gpu_min_particles: int):
    """``(namespace, reason)``: the host's NumPy for a GPU request below the size where the
    GPU pays (``gpu_min_particles``, an option of each packer), else ``xp`` unchanged."""
    if backend_name(xp) == "cupy" and n < gpu_min_particles:
        return np, f"host numpy: N = {n} < gpu_min_particles = {gpu_min_particles}"
    return xp, ""


def pack(shape: Shape, phi: float, box: float = 100.0, packing: str = "penetrable",
         seed=None, tolerance: float = 1e-4, backend: str = "auto", **options) -> Packing:
    """Build a packing of congruent particles in the periodic box ``[0, box)^2``.

    Parameters
    ----------
    shape : Shape
        :class:`~pipeline.shapes.RegularPolygon`, :class:`~pipeline.shapes.SuperEllipse` or
        :class:`~pipeline.shapes.Disk`.
    phi : float
        Target particle fraction in (0, 1).
    box : float
        Side of the periodic box (box units; more than four particle diameters).
    packing : {"penetrable", "impenetrable"}
        Boolean model conditioned on ``|phi_true - phi| <= tolerance``
        (:mod:`.penetrable`), or the paper's DEM relaxed until no pair overlaps
        (:mod:`.dem`; ``N = round(phi box^2 / A)``, so its fraction is ``N A / box^2``).
    seed : int, numpy.random.SeedSequence or None
        Seed of the host random generator (None: fresh entropy).
    tolerance : float
        Window half-width of the penetrable fraction (> 0).
    backend : {"auto", "numpy", "cupy"}
        Array backend. A GPU request runs the packer on the host's NumPy when the pack is
        too small for the GPU to pay (option ``gpu_min_particles``; ``info["dispatch"]``).
    **options
        Fields of :class:`~pipeline.options.PenetrableOptions` or
        :class:`~pipeline.options.ImpenetrableOptions`.

    Returns
    -------
    Packing
        Poses on the host; ``phi`` is the exact fraction; ``info`` holds the packer's
        diagnostics (``seconds``, ``steps``/``n_proposals``, error bounds, ``backend``).

    Raises
    ------
    InvalidParameter
        Impossible or malformed requests: phi outside (0, 1), phi above
        :func:`~.limits.max_fraction` for an impenetrable pack, tolerance <= 0, unknown or
        out-of-range options.
    PackingError
        The packer ran out of budget (the message says which option to change).
    """
    if not isinstance(shape, Shape):
        raise InvalidParameter("shape", shape, "must be a RegularPolygon, SuperEllipse or Disk")
    phi = _number("phi", phi)
    if not 0.0 < phi < 1.0:
        raise InvalidParameter("phi", phi, "must lie in (0, 1)")
    box = _number("box", box)
    if box <= 4.0 * shape.circumradius:
        raise InvalidParameter("box", box, f"must exceed four particle radii "
                               f"({4.0 * shape.circumradius:.4g})")
    tolerance = _number("tolerance", tolerance)
    if tolerance <= 0.0:
        raise InvalidParameter("tolerance", tolerance, "must be > 0")
    if packing not in PACKINGS:
        raise InvalidParameter("packing", packing, "must be 'penetrable' or 'impenetrable'")
    integer = isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
    if not (seed is None or isinstance(seed, np.random.SeedSequence) or (integer and seed >= 0)):
        raise InvalidParameter("seed", seed, "must be an int >= 0, a numpy SeedSequence or None")
    xp = get_namespace(backend)
    rng = np.random.default_rng(seed)
    if packing == "penetrable":
        if tolerance >= 0.5 * min(phi, 1.0 - phi):
            raise InvalidParameter("tolerance", tolerance,
                                   f"must be below half of min(phi, 1 - phi) = "
                                   f"{0.5 * min(phi, 1.0 - phi):g}")
        opts = _options(PenetrableOptions, {**options, "tolerance": tolerance})
        xp, why = _dispatch(xp, boolean_count(shape, phi, box), opts.gpu_min_particles)
        result = pack_penetrable(shape, phi, box, rng, xp, opts)
    else:
        opts = _options(ImpenetrableOptions, options)
        # the sampled overlap (10^6 points per pair) always pays on the GPU
        gpu_min = 0 if opts.overlap == "sampled" else opts.gpu_min_particles
        xp, why = _dispatch(xp, dem_count(shape, phi, box), gpu_min)
        result = pack_impenetrable(shape, phi, box, rng, xp, opts)
    info = dict(result.info)
    info["backend"] = backend_name(xp)
    if why:
        info["dispatch"] = why
    return Packing(result.shape, result.x, result.y, result.angle, box=result.box,
                   phi=result.phi, info=info)

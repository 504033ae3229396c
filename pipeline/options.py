"""Option records shared by the kernels and the study file (explicit registry).

Each dataclass here is both the keyword set of a kernel (``pack(..., **options)``,
``s2(..., **options)``) and the schema of the matching study-file section: the study validator
refuses keys that are not fields and values of the wrong type, so adding a field here is all
it takes to expose a new setting to users. Defaults are the documented defaults.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields

__all__ = [
    "PenetrableOptions",
    "ImpenetrableOptions",
    "S2Options",
    "S3Options",
    "option_fields",
]


@dataclass(frozen=True)
class PenetrableOptions:
    """Boolean-model packer (paper §2.2).

    Attributes
    ----------
    tolerance : float
        Accept a realization when ``|phi_measured - phi| <= tolerance``, where
        phi_measured is the exact union fraction and its error bound is subtracted from the
        tolerance (see :mod:`pipeline.packing.penetrable`).
    max_attempts : int
        Budget of single-particle proposals before :class:`~pipeline.errors.PackingError`.
    sweeps : float
        Gibbs updates per particle inside the window after entering it (1 = every particle
        redrawn once from its conditional law, which removes the bias of the approach).
    window : float
        The chain's final window is ``window * tolerance`` around phi; the rest of the
        tolerance absorbs the chain estimator's per-move error and the exact check's error.
    mix_window : float
        Half-width of the window in which the Gibbs sweeps run when it is wider than the
        final window (default 1e-4: the accumulated error of the chain estimator over a sweep
        is of this order, so a narrower mixing window would be spurious precision; 0 mixes
        in the final window itself, ~tolerance/1e-4 times slower).
    rows_per_d_eq : int
        Lines per ``d_eq`` of the chain's incremental estimator (exact in x).
    batch : int
        Proposals evaluated together for one particle (one vectorized call).
    check_vertices : int
        Vertices of the area-preserving polygonization of curved shapes in the exact check
        (polygons are exact).
    chain_vertices : int
        Vertices of the area-preserving polygon that stands for a curved shape in the chain
        (the exact check always uses the true shape's fine polygonization).
    max_proposals_per_update : int
        Proposals for one particle before it stays where it is (still an exact kernel).
    max_checks : int
        Exact checks before giving up with PackingError.
    gpu_min_particles : int
        With a GPU backend, the chain runs on the host's NumPy unless ``N`` is at least
        this. The default never uses the GPU: each move updates one bounding box after the
        last, a chain of small dependent steps in which a GPU only adds launch latency
        (Table 5 case: 6.5-12 s on an H100 against 1.9-2.4 s on one CPU core). 0 forces
        the GPU.
    """

    tolerance: float = 1e-4
    max_attempts: int = 1_000_000
    sweeps: float = 1.0
    window: float = 0.5
    mix_window: float = 1e-4
    rows_per_d_eq: int = 32
    batch: int = 64
    check_vertices: int = 256
    chain_vertices: int = 128
    max_proposals_per_update: int = 4096
    max_checks: int = 20
    gpu_min_particles: int = 2**62


@dataclass(frozen=True)
class ImpenetrableOptions:
    """DEM relaxation of random overlapping poses (paper §2.1, Table 2, eqs. 5-13).

    Units: box units for lengths, mass = ``density`` x area, time such that the defaults
    give a contact period of ~0.2 for d_eq = 5 (only ratios matter for the final pack).

    Attributes
    ----------
    overlap : {"exact", "sampled"}
        Overlap area and centroid by convex polygon clipping (fast), or by the paper's
        uniform point sampling of the pair's bounding rectangle (``sample_points`` points).
    polygon_vertices : int
        Vertices of the area-preserving polygonization of curved shapes (``exact``).
    sample_points : int
        Points per pair for ``sampled`` (the paper uses >= 10^6; slow on a CPU).
    k_n, k_t : float
        Normal spring constant (force per ``sqrt(2 S_o / pi)``, eq. 5) and tangential one
        (eq. 8, acting on the tangential slip of one step).
    gamma_n, gamma_t : float or None
        Normal and tangential viscous damping (force per velocity, eqs. 7 and 9); None:
        ``damping`` times the critical damping ``2 sqrt(k_n m / 2)`` and half of gamma_n.
    damping : float
        Normal damping ratio used when ``gamma_n`` is None. Kept low (0.05) on purpose:
        with strong damping the relaxation freezes each Poisson cluster of the overlapping
        start where it forms, and the pack keeps a large-scale density excess (at phi 0.5,
        S2 stays ~0.02 above phi^2 out to r = 5 d_eq at damping 0.6; ~0.001 at 0.05, the
        level of a penetrable pack), at about twice the steps.
    mu : float
        Coulomb friction coefficient.
    dt : float or None
        Time step; None: ``dt_fraction`` times the contact period ``2 pi sqrt(m / (2 k_n))``.
    dt_fraction : float
        Time step as a fraction of the contact period when ``dt`` is None.
    max_steps : int
        Step budget before :class:`~pipeline.errors.PackingError`.
    density : float
        Mass per unit area of the particles.
    margin : float
        Contact shapes are the particles scaled by ``1 + margin`` (curved shapes' polygons
        further, to contain the true curve): relaxing them to zero overlap leaves the true
        shapes a gap; the DEM stops as soon as the true shapes are certified disjoint.
    skin : float
        Verlet-list skin (box units); the list is rebuilt after a move of ``skin / 2``.
    check_every : int
        Steps between tests of the true shapes of the overlapping contact pairs.
    patience : int
        Steps without a 0.1 % decrease of the total contact overlap before the DEM declares
        the pack jammed (PackingError).
    normal : {"auto", "centres", "area"}
        Direction of the normal force: ``centres``, the line of centres through the overlap
        centroid (the paper, Table 3); ``area``, the gradient of the overlap area
        (perpendicular to the chord between the two boundary crossings, the energy-based
        normal of the paper's Table 1; ``exact`` only), which separates elongated particles
        lying side by side that the centre line pushes along their length; ``auto``, the
        paper's normal until the total overlap stalls for ``switch_after`` steps, then the
        area normal (``info["normal_switch_step"]`` says when).
    switch_after : int
        Steps without progress before ``auto`` switches to the area normal.
    drag : float
        Background drag, not in the paper: every translational and angular velocity decays
        by ``exp(-drag)`` per contact period ``2 pi sqrt(m / (2 k_n))``, contact or not
        (0 = the paper's model). Without it the energy of the overlapping start turns into a
        dissipative granular gas that clusters before it cools: impenetrable triangles and
        ellipses kappa 5 at phi 0.5 kept voids of several d_eq (S2 0.009 above phi^2 over
        r = 2-5 d_eq). A uniform drag cools the gas without that feedback: the excess falls
        to the noise (<= 0.001) for every shape tried at phi 0.2-0.8, with 3-10x fewer
        steps. Much stronger drag (~2) freezes the clusters of the random start instead, as
        strong contact damping does.
    gpu_min_particles : int
        With a GPU backend and ``overlap: exact``, packs of fewer particles run on the host's
        NumPy. A DEM step is ~600 small array operations, launch-bound on a GPU: on an H100
        with its kernels compiled, ~12 ms per step for polygons and ~35 ms for curved shapes
        at any N up to 10^4. Whole packs at phi 0.7 (``benchmarks/gpu_dem_crossover.py``,
        docs/packing.md): the host is faster up to N 1000, the GPU 1.8-2x faster at 2000 and
        ~10x at 10^4 (squares 1.7 s against 19 s, super-ellipses 4.9 s against 46 s).
        ``sampled`` overlaps always use the GPU (10^6 points per pair). 0 forces the GPU.
    """

    overlap: str = "exact"
    polygon_vertices: int = 64
    sample_points: int = 1_000_000
    k_n: float = 1.0e4
    k_t: float = 5.0e3
    gamma_n: float | None = None
    gamma_t: float | None = None
    damping: float = 0.05
    mu: float = 0.3
    dt: float | None = None
    dt_fraction: float = 0.06
    max_steps: int = 200_000
    density: float = 1.0
    margin: float = 1.0e-3
    skin: float = 0.5
    check_every: int = 5
    patience: int = 20_000
    normal: str = "auto"
    switch_after: int = 300
    gpu_min_particles: int = 2000
    drag: float = 0.6


@dataclass(frozen=True)
class S2Options:
    """Two-point correlation output.

    Attributes
    ----------
    r_max, dr : float
        Distances ``r = 0, dr, ..., r_max`` (box units, r_max included).
    method : {"fft", "lines"}
        Periodic FFT autocorrelation of the raster, or the paper's random segments.
    resolution : int
        Raster pixels per ``d_eq`` (``fft``).
    n_lines : int
        Random segments per r (``lines``).
    """

    r_max: float = 25.0
    dr: float = 0.25
    method: str = "fft"
    resolution: int = 32
    n_lines: int = 100_000


@dataclass(frozen=True)
class S3Options:
    """Three-point correlation output ``S3(r1, r2, theta)``, theta in degrees.

    Attributes
    ----------
    r1, r2 : list of float
        Side lengths (box units).
    theta : list of float
        Angle between the two sides (degrees, 0 to 180).
    method : {"fft", "triangles"}
        FFT correlation of ``I * shift(I, r1)`` with ``I``, or the paper's random triangles.
    resolution : int
        Raster pixels per ``d_eq`` (``fft``).
    n_triangles : int
        Random triangles per (r1, r2, theta) (``triangles``).
    """

    r1: list = field(default_factory=lambda: [0.0, 2.5, 5.0])
    r2: list = field(default_factory=lambda: [0.0, 2.5, 5.0])
    theta: list = field(default_factory=lambda: [0.0, 10.0, 60.0])
    method: str = "fft"
    resolution: int = 32
    n_triangles: int = 100_000


def option_fields(cls) -> dict:
    """``{name: (type annotation string, default)}`` of an options dataclass."""
    out = {}
    for f in fields(cls):
        default = f.default if f.default_factory is MISSING else f.default_factory()
        out[f.name] = (f.type, default)
    return out

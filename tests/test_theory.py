"""Theory references: covariograms, three-translate overlaps, Boolean S2/S3, exact S2."""

import math

import numpy as np
import pytest
import shapely
from corr_helpers import boolean_count, boolean_realization

import pipeline as pl
from pipeline import theory as th
from pipeline.theory_exact import pair_list

PENT = pl.RegularPolygon(sides=5)
TRI = pl.RegularPolygon(sides=3)
SQUARE = pl.RegularPolygon(sides=4)
ELL = pl.SuperEllipse(kappa=2.0, m=1.0)
DISK = pl.Disk()
SUPER = pl.SuperEllipse(kappa=1.5, m=2.0)


# ----------------------------------------------------------------------------- covariograms
def test_disk_covariogram_closed_form_vs_polygon_clipping():
    r = np.linspace(0, 5.2, 27)
    closed = th.disk_covariogram(2.5, r)
    clipped = th.directional_covariogram(DISK, r, [0.1, 1.3], n_vertices=256, method="clip")
    # the 256-gon's own error (area-preserving: second order in the vertex spacing)
    assert np.abs(clipped - closed).max() < 2e-4
    assert closed[0] == pytest.approx(math.pi * 2.5**2, rel=1e-14)
    assert np.all(closed[r >= 5.0] == 0)


@pytest.mark.parametrize("shape", [PENT, TRI, SQUARE, ELL, SUPER], ids=lambda s: s.label)
def test_covariogram_methods_agree_and_cauchy_slope(shape):
    r = np.linspace(0, 2.2 * shape.circumradius, 23)
    auto = th.covariogram(shape, r, n_angles=16)
    chords = th.covariogram(shape, r, n_angles=16, method="chords")
    clip = th.covariogram(shape, r, n_angles=16, method="clip", n_vertices=128)
    curved = shape.family != "polygon"
    # chords: O(n_lines^-2) quadrature in the line offset; clip of curved shapes: the
    # 128-gon's own error
    assert np.abs(auto - chords).max() < 2e-6
    assert np.abs(auto - clip).max() < (1e-4 if curved else 1e-10)
    # the angular midpoint rule converges at second order: 16, 32 angles against 512
    if not curved:
        fine = th.covariogram(shape, r)
        e16 = np.abs(auto - fine).max()
        e32 = np.abs(th.covariogram(shape, r, n_angles=32) - fine).max()
        assert e32 < 0.3 * e16 and e16 < 5e-3
    assert auto[0] == pytest.approx(shape.area, abs=1e-9)
    assert np.all(np.diff(auto) <= 1e-9)                 # decreasing
    assert auto[-1] < 1e-12                              # zero beyond the diameter
    # Cauchy: gamma'(0) = -P/pi (second order finite difference; the curvature is O(r))
    d = 1e-3
    g = th.covariogram(shape, [0.0, d, 2 * d])
    slope = (-3 * g[0] + 4 * g[1] - g[2]) / (2 * d)
    assert slope == pytest.approx(-shape.perimeter / math.pi, rel=5e-5)


def test_ellipse_closed_form_is_the_affine_disk():
    psi = np.array([0.0, 0.4, 1.1])
    r = np.linspace(0, 7.5, 16)
    closed = th.directional_covariogram(ELL, r, psi, method="closed")
    chords = th.directional_covariogram(ELL, r, psi, method="chords")
    clip = th.directional_covariogram(ELL, r, psi, method="clip", n_vertices=128)
    assert np.abs(closed - chords).max() < 1e-6
    assert np.abs(closed - clip).max() < 1e-4


# ----------------------------------------------------------------------------- three translates
def _shapely_triple(shape, a, b, n=2048):
    p = shapely.Polygon(shape.polygon(n, "area"))
    out = []
    for va, vb in zip(a, b, strict=True):
        q = shapely.affinity.translate(p, *va)
        s = shapely.affinity.translate(p, *vb)
        out.append(p.intersection(q).intersection(s).area)
    return np.array(out)


@pytest.mark.parametrize("shape", [DISK, ELL, PENT, TRI, SUPER], ids=lambda s: s.label)
def test_triple_overlap_matches_shapely(shape):
    rng = np.random.default_rng(3)
    R = shape.circumradius
    a = rng.uniform(-1.2 * R, 1.2 * R, (40, 2))
    b = rng.uniform(-1.2 * R, 1.2 * R, (40, 2))
    a[:3] = [[0, 0], [1.0, 0.5], [0.7, -0.2]]               # coinciding translates
    b[:3] = [[1.0, 0.3], [1.0, 0.5], [0, 0]]
    got = th.triple_overlap(shape, a, b)
    ref = _shapely_triple(shape, a, b, n=4096 if shape.family != "polygon" else 0)
    tol = 1e-9 if shape.family == "polygon" else (5e-4 if shape is SUPER else 5e-5)
    assert np.abs(got - ref).max() < tol
    pair = th.pair_overlap(shape, a)
    assert np.abs(th.triple_overlap(shape, a, np.zeros_like(a)) - pair).max() < tol


# ----------------------------------------------------------------------------- Boolean limits
@pytest.mark.parametrize("shape", [DISK, PENT, ELL], ids=lambda s: s.label)
def test_boolean_s2_limits(shape):
    box, phi = 100.0, 0.5
    N = boolean_count(shape, phi, box)
    A, L2 = shape.area, box**2
    pm = th.boolean_matrix_fraction(shape, N, box)
    assert pm == pytest.approx((1 - A / L2) ** N)
    assert pm == pytest.approx(1 - phi, abs=2e-3)
    r = np.array([0.0, 1e-5, 2e-5, 2.1 * shape.circumradius, 50.0])
    s2 = th.boolean_s2(shape, r, N, box)
    assert s2[0] == pytest.approx(1 - pm, abs=1e-9)
    # beyond the grain diameter: the fixed-N far value, ~ phi^2 up to O(N A^2 / L^4)
    far = 1 - 2 * pm + (1 - 2 * A / L2) ** N
    assert s2[3] == pytest.approx(far, abs=1e-12) and s2[4] == pytest.approx(far, abs=1e-12)
    assert abs(far - (1 - pm) ** 2) < 2 * N * (A / L2) ** 2
    # slope -s/pi with s the union's specific perimeter N P (1 - A/L^2)^(N-1) / L^2
    slope = (-3 * s2[0] + 4 * s2[1] - s2[2]) / 2e-5
    s = th.boolean_specific_perimeter(shape, N, box)
    assert s == pytest.approx(N * shape.perimeter * (1 - A / L2) ** (N - 1) / L2)
    assert slope == pytest.approx(-s / math.pi, rel=1e-3)
    # matrix phase: S2_mm = 1 - 2 phi + S2
    mm = th.boolean_s2(shape, r, N, box, phase="matrix")
    assert np.allclose(mm, 1 - 2 * (1 - pm) + s2, atol=1e-12)


@pytest.mark.parametrize("shape", [DISK, PENT, ELL], ids=lambda s: s.label)
def test_boolean_s3_degeneracies(shape):
    box, N = 60.0, 100
    r = np.array([0.0, 1.3, 3.0, 7.0])
    theta = np.array([0.0, 45.0, 180.0])
    s3 = th.boolean_s3(shape, r, r, theta, N, box, n_angles=64)
    s2 = th.boolean_s2(shape, r, N, box, n_angles=64)
    phi = th.boolean_s1(shape, N, box)
    assert np.allclose(s3[0, 0], phi, atol=1e-12)                    # S3(0, 0, θ) = φ
    assert np.abs(s3[:, 0, :] - s2[:, None]).max() < 2e-6            # S3(r, 0, θ) = S2(r)
    assert np.abs(s3[0, :, :] - s2[:, None]).max() < 2e-6            # S3(0, r, θ) = S2(r)
    assert np.abs(np.diagonal(s3[:, :, 0]) - s2).max() < 2e-6        # S3(r, r, 0) = S2(r)
    # θ = 180°, r1 = r2 = r: the third point is at 2r; matrix-phase identity holds too
    mmm = th.boolean_s3(shape, r, r, theta, N, box, phase="matrix", n_angles=64)
    assert np.all(mmm > 0) and np.all(mmm <= 1)
    # far apart: the particle-phase S3 approaches phi^3 (up to the fixed-N O(1/N) terms)
    far = th.boolean_s3(shape, [20.0], [20.0], [90.0], N, box, n_angles=16)[0, 0, 0]
    assert far == pytest.approx(phi**3, abs=3 * N * (shape.area / box**2) ** 2)


def test_disk_s3_orientation_free():
    # for disks the triangle orientation does not matter: 4 angles equal 64
    a = th.boolean_s3(DISK, [2.0, 4.0], [1.0, 3.0], [30.0, 100.0], 80, 50.0, n_angles=4)
    b = th.boolean_s3(DISK, [2.0, 4.0], [1.0, 3.0], [30.0, 100.0], 80, 50.0, n_angles=64)
    assert np.abs(a - b).max() < 1e-13


# ----------------------------------------------------------------------------- against realizations
@pytest.mark.parametrize("shape", [DISK, PENT, ELL], ids=lambda s: s.label)
def test_boolean_s2_matches_mean_of_realizations(shape):
    box, phi, n_real = 50.0, 0.5, 32
    N = boolean_count(shape, phi, box)
    r = np.arange(0, 25.001, 0.5)
    rng = np.random.default_rng(20220 + len(shape.label))
    runs = np.array([pl.s2(boolean_realization(shape, phi, box, rng), r, resolution=24,
                           backend="numpy") for _ in range(n_real)])
    mean, sem = runs.mean(0), runs.std(0, ddof=1) / math.sqrt(n_real)
    theory = th.boolean_s2(shape, r, N, box)
    z = (mean - theory) / sem
    assert np.abs(z).max() < 4.0, z


@pytest.mark.parametrize("shape", [DISK, PENT, ELL], ids=lambda s: s.label)
def test_boolean_s3_matches_mean_of_realizations(shape):
    box, phi, n_real = 40.0, 0.4, 30
    N = boolean_count(shape, phi, box)
    r1, r2, theta = [0.0, 2.0, 5.0], [1.0, 3.0], [0.0, 60.0, 180.0]
    rng = np.random.default_rng(7)
    runs = np.array([pl.s3(boolean_realization(shape, phi, box, rng), r1, r2, theta,
                           resolution=16, n_orientations=16, backend="numpy")
                     for _ in range(n_real)])
    mean, sem = runs.mean(0), runs.std(0, ddof=1) / math.sqrt(n_real)
    theory = th.boolean_s3(shape, r1, r2, theta, N, box, n_angles=64)
    z = (mean - theory) / sem
    assert np.abs(z).max() < 4.0, z


# ----------------------------------------------------------------------------- exact S2
def test_pair_list_periodic_images():
    x, y = np.array([1.0, 19.0]), np.array([10.0, 10.0])
    i, j, dx, dy, w = pair_list(x, y, 20.0, 6.0)
    # the two particles are 2 apart through the seam; each sees its own images at 20 only
    assert sorted(zip(i, j, np.round(dx, 9), dy, w, strict=True)) == [(0, 1, -2.0, 0.0, 2.0)]


def test_exact_s2_cross_term_matches_shapely():
    # two pentagons across the periodic seam; the cross term on the same angle grid
    box, M = 30.0, 64
    pack = pl.Packing(PENT, [1.0, 25.5], [5.0, 6.0], [0.2, 1.1], box)
    r = np.array([0.0, 1.0, 3.5, 6.0, 9.0])
    exact = th.exact_s2(pack, r, n_angles=M)
    polys = [shapely.Polygon(p) for p in PENT.world_polygons(pack.x, pack.y, pack.angle)]
    ref = np.zeros(len(r))
    psi = 2 * np.pi * (np.arange(M) + 0.5) / M
    for k, rr in enumerate(r):
        for p in psi:
            for a in range(2):
                for b in range(2):
                    if a == b:
                        continue
                    for ox in (-box, 0, box):
                        for oy in (-box, 0, box):
                            q = shapely.affinity.translate(
                                polys[b], ox - rr * math.cos(p), oy - rr * math.sin(p))
                            ref[k] += polys[a].intersection(q).area
    ref = (ref / M + 2 * th.covariogram(PENT, r)) / box**2
    assert np.abs(exact - ref).max() < 1e-12


def test_exact_s2_refuses_overlapping_particles():
    pack = pl.Packing(PENT, [10.0, 12.0], [10.0, 10.5], [0.0, 0.3], 30.0)
    with pytest.raises(pl.InvalidParameter) as err:
        th.exact_s2(pack, [0.0, 1.0])
    assert err.value.name == "pack"
    with pytest.raises(pl.InvalidParameter) as err:
        th.exact_s2(pl.Packing(PENT, [10.0], [10.0], [0.0], 30.0), [16.0])
    assert err.value.name == "r"

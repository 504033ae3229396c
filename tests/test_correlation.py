"""S1, S2, S3 estimators: limits, degeneracies, exact per-configuration values, MC vs FFT."""

import math

import numpy as np
import pytest
from corr_helpers import rsa

import pipeline as pl
from pipeline import theory as th
from pipeline.backend import cupy_available
from pipeline.errors import InvalidParameter

PENT = pl.RegularPolygon(sides=5)
TRI = pl.RegularPolygon(sides=3)
ELL = pl.SuperEllipse(kappa=2.0, m=1.0)
R_EXACT = np.arange(0.0, 15.001, 0.5)          # r <= 3 d_eq


@pytest.fixture(scope="module")
def pent50():
    return rsa(PENT, 50.0, 0.4, 3)


@pytest.fixture(scope="module")
def exact100():
    """Non-overlapping pentagons and triangles, box 100, phi 0.4, with their exact S2."""
    out = {}
    for shape in (PENT, TRI):
        pack = rsa(shape, 100.0, 0.4, 2)
        out[shape.label] = (pack, th.exact_s2(pack, R_EXACT, n_angles=256))
    return out


# ----------------------------------------------------------------------------- arguments
@pytest.mark.parametrize(
    "call, name",
    [
        (lambda p: pl.s2(p, [-0.5, 1.0]), "r"),
        (lambda p: pl.s2(p, [0.0, 25.5]), "r"),
        (lambda p: pl.s2(p, [np.nan]), "r"),
        (lambda p: pl.s2(p, [1.0], resolution=3), "resolution"),
        (lambda p: pl.s2(p, [1.0], resolution=-2), "resolution"),
        (lambda p: pl.s2(p, [1.0], method="grid"), "method"),
        (lambda p: pl.s2(p, [1.0], method="lines", n_lines=0), "n_lines"),
        (lambda p: pl.s2(p, [1.0], phase="pore"), "phase"),
        (lambda p: pl.s2(p, [1.0], backend="tpu"), "backend"),
        (lambda p: pl.s3(p, [-1.0], [1.0], [0.0]), "r1"),
        (lambda p: pl.s3(p, [1.0], [30.0], [0.0]), "r2"),
        (lambda p: pl.s3(p, [1.0], [1.0], [190.0]), "theta"),
        (lambda p: pl.s3(p, [1.0], [1.0], [-5.0]), "theta"),
        (lambda p: pl.s3(p, [1.0], [1.0], [10.0], resolution=2), "resolution"),
        (lambda p: pl.s3(p, [1.0], [1.0], [10.0], n_orientations=7), "n_orientations"),
        (lambda p: pl.s3(p, [1.0], [1.0], [10.0], method="x"), "method"),
        (lambda p: pl.s1(p, method="pixels"), "method"),
        (lambda p: pl.s2("not a pack", [1.0]), "pack"),
    ],
)
def test_bad_arguments_name_the_argument(pent50, call, name):
    with pytest.raises(InvalidParameter) as err:
        call(pent50)
    assert err.value.name == name
    assert str(err.value).startswith(name)


def test_resolution_threshold_is_the_inradius_in_pixels():
    # an elongated ellipse needs more pixels per d_eq than a disk
    thin = pl.SuperEllipse(kappa=5.0, m=1.0)
    pack = pl.Packing(thin, [10.0], [10.0], [0.3], 40.0)
    need = pl.correlation.MIN_INRADIUS_PIXELS * thin.d_eq / thin.inradius
    with pytest.raises(InvalidParameter, match="too low to resolve"):
        pl.s2(pack, [0.0], resolution=0.95 * need)
    pl.s2(pack, [0.0], resolution=1.1 * need)


# ----------------------------------------------------------------------------- S1
def test_s1_methods_agree(pent50):
    p = pent50
    exact = p.n_particles * PENT.area / p.box**2          # no overlaps
    assert pl.s1(p) == pytest.approx(exact, abs=1e-6)
    assert pl.s1(p, phase="matrix") == pytest.approx(1 - exact, abs=1e-6)
    assert pl.s1(p, method="raster") == pytest.approx(exact, abs=1e-3)
    pts = pl.s1(p, method="points", n_points=250_000, seed=4)
    assert abs(pts - exact) < 4 * math.sqrt(exact * (1 - exact) / 250_000)
    assert pl.s1(p, method="points", n_points=10_000, seed=4) == pl.s1(
        p, method="points", n_points=10_000, seed=np.random.default_rng(4))


# ----------------------------------------------------------------------------- S2 FFT
def test_s2_limits_and_matrix_phase(pent50):
    p = pent50
    r = np.array([0.0, 0.3, 2.0, 7.0, 25.0])
    s2 = pl.s2(p, r)
    phi = pl.s1(p, method="raster")
    assert s2[0] == phi                                   # r = 0: the raster's fraction
    mm = pl.s2(p, r, phase="matrix")
    assert np.allclose(mm, 1 - 2 * phi + s2, atol=1e-12)  # complementary raster
    assert abs(s2[-1] - phi**2) < 0.02                    # one realization fluctuates
    assert np.all(np.diff(s2[:3]) < 0)


def test_s2_single_particle_is_its_covariogram():
    box = 40.0
    for shape in (PENT, TRI, ELL):
        pack = pl.Packing(shape, [13.3], [21.7], [0.77], box)
        r = np.arange(0, 2.1 * shape.circumradius, 0.25)
        err = pl.s2(pack, r) - th.covariogram(shape, r) / box**2
        # a few pixels of lattice-count noise out of a 256^2 raster
        assert np.abs(err).max() < 1e-4


@pytest.mark.parametrize("label", ["pentagon", "triangle"])
def test_s2_fft_matches_exact_clipped_s2(exact100, label):
    pack, exact = exact100[label]
    err = pl.s2(pack, R_EXACT, resolution=32) - exact
    print(f"{label}: mean |err| {np.abs(err).mean():.2e}, max {np.abs(err).max():.2e}")
    assert np.abs(err).mean() < 2e-4
    assert np.abs(err).max() < 6e-4


def test_s2_fft_is_unbiased_over_subpixel_offsets(pent50):
    # averaging rasters at random sub-pixel offsets removes the lattice-count noise; what is
    # left is the estimator's own bias (interpolation, orientation average): ~1e-5
    exact = th.exact_s2(pent50, R_EXACT, n_angles=256)
    val, se = pl.s2(pent50, R_EXACT, return_error=True, n_offsets=16, seed=11)
    err = val - exact
    assert np.abs(err).mean() < 4e-5
    assert np.abs(err / se).max() < 4.5
    assert np.all(se > 0) and np.all(se < 2e-4)


def test_s2_fft_ellipse_against_polygonized_exact():
    # cross terms through a 12-gon (the self term stays exact): error ~1e-5
    pack = rsa(ELL, 40.0, 0.35, 1)
    r = np.arange(0, 10.001, 0.5)
    exact = th.exact_s2(pack, r, n_angles=256, n_vertices=12)
    val, se = pl.s2(pack, r, return_error=True, n_offsets=8, seed=2)
    assert np.abs(val - exact).mean() < 6e-5
    assert np.abs(pl.s2(pack, r) - exact).max() < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("shape, n_vertices", [(PENT, 5), (TRI, 3), (ELL, 16)],
                         ids=["pentagon", "triangle", "ellipse"])
def test_s2_fft_single_raster_error_over_configurations(shape, n_vertices):
    # the single-raster error is the raster's lattice-count noise; at box 100 and 32 px per
    # d_eq it stays within the targets for every configuration
    for seed in range(3):
        pack = rsa(shape, 100.0, 0.4, 100 + seed)
        # the RSA keeps circumscribed 64-gons apart; the reference's 16-gons of touching
        # ellipses may still overlap a little (seed 100: 4.6e-3 in all, 1.1e-6 of N A, a
        # double count of 4.6e-7 in S2, far below the tolerances asserted here)
        exact = th.exact_s2(pack, R_EXACT, n_angles=256, n_vertices=n_vertices,
                            overlap_tol=1e-5)
        err = pl.s2(pack, R_EXACT) - exact
        print(f"{shape.label} seed {seed}: mean {np.abs(err).mean():.2e} "
              f"max {np.abs(err).max():.2e} at r=0 {err[0]:.2e}")
        assert np.abs(err).mean() < 2e-4 and np.abs(err).max() < 6e-4


def test_s2_slope_at_origin_is_minus_s_over_pi(exact100):
    pack, _ = exact100["pentagon"]
    s = pack.n_particles * PENT.perimeter / pack.box**2   # no overlaps: all perimeter is surface
    r = np.linspace(0, 0.6, 13)
    s2 = pl.s2(pack, r)
    c = np.polyfit(r, s2, 2)
    assert -c[1] == pytest.approx(s / math.pi, rel=1e-2)


# ----------------------------------------------------------------------------- MC vs FFT
def test_lines_within_four_standard_errors_of_fft(pent50):
    r = np.array([0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0])
    fft = pl.s2(pent50, r)
    val, se = pl.s2(pent50, r, method="lines", n_lines=100_000, seed=5, return_error=True)
    assert np.all(se > 0)
    assert np.abs((val - fft) / se).max() < 4.0
    again = pl.s2(pent50, r, method="lines", n_lines=100_000, seed=5)
    assert np.array_equal(val, again)


# ----------------------------------------------------------------------------- S3
def test_s3_degeneracies(pent50):
    p = pent50
    r = np.array([0.0, 1.5, 4.0, 6.0])
    theta = np.array([0.0, 60.0, 150.0])
    s3 = pl.s3(p, r, r, theta)
    assert s3.shape == (4, 4, 3)
    s2 = pl.s2(p, r)
    assert np.all(s3[0, 0] == s2[0])                              # S3(0, 0, θ) = φ
    assert np.abs(s3[0] - s2[:, None]).max() < 1e-12              # S3(0, r, θ) = S2(r)
    assert np.abs(s3[:, 0] - s2[:, None]).max() < 1e-4            # S3(r, 0, θ) = S2(r)
    assert np.abs(np.diagonal(s3[:, :, 0]) - s2).max() < 1e-4     # S3(r, r, 0) = S2(r)
    assert np.all(s3 <= s2[:, None, None] + 1e-4)                 # S3 <= S2(r1)


def test_triangles_within_four_standard_errors_of_fft(pent50):
    r1, r2, theta = [0.0, 1.5, 4.0], [0.0, 2.0, 5.0], [0.0, 60.0, 150.0]
    fft = pl.s3(pent50, r1, r2, theta)
    val, se = pl.s3(pent50, r1, r2, theta, method="triangles", n_triangles=100_000, seed=9,
                    return_error=True)
    assert val.shape == fft.shape == se.shape
    assert np.abs((val - fft) / se).max() < 4.0


def test_s3_fft_errors_from_subpixel_offsets(pent50):
    args = ([0.0, 2.0], [0.0, 3.0], [0.0, 60.0])
    val, se = pl.s3(pent50, *args, return_error=True, n_offsets=4, seed=3, n_orientations=16)
    one = pl.s3(pent50, *args, n_orientations=16)
    assert val.shape == se.shape == one.shape == (2, 2, 2)
    assert np.all(se > 0) and np.all(se < 5e-4)
    assert np.abs(val - one).max() < 6 * se.max()


def test_s3_matrix_phase_inclusion_exclusion(pent50):
    # S3_mmm = 1 - 3φ + S2(r1) + S2(r2) + S2(|BC|) - S3 (exact for the continuum; on the
    # raster up to the interpolation and orientation sampling of each term)
    r1, r2, th_deg = 2.0, 3.0, 60.0
    mmm = pl.s3(pent50, [r1], [r2], [th_deg], phase="matrix")[0, 0, 0]
    ppp = pl.s3(pent50, [r1], [r2], [th_deg])[0, 0, 0]
    r3 = math.sqrt(r1**2 + r2**2 - 2 * r1 * r2 * math.cos(math.radians(th_deg)))
    s2 = pl.s2(pent50, [0.0, r1, r2, r3])
    assert mmm == pytest.approx(1 - 3 * s2[0] + s2[1] + s2[2] + s2[3] - ppp, abs=3e-4)


# ----------------------------------------------------------------------------- GPU
@pytest.mark.gpu
@pytest.mark.skipif(not cupy_available(), reason="needs CuPy and a GPU")
def test_cpu_and_gpu_agree(pent50):
    p = pent50
    r = np.arange(0, 25.001, 0.25)
    assert abs(pl.s1(p, backend="numpy") - pl.s1(p, backend="cupy")) < 1e-6
    a, b = pl.s2(p, r, backend="numpy"), pl.s2(p, r, backend="cupy")
    assert isinstance(b, np.ndarray) and np.abs(a - b).max() < 1e-5
    args = ([0.0, 2.0], [1.0, 3.0], [0.0, 90.0])
    a3 = pl.s3(p, *args, n_orientations=8, backend="numpy")
    b3 = pl.s3(p, *args, n_orientations=8, backend="cupy")
    assert isinstance(b3, np.ndarray) and np.abs(a3 - b3).max() < 1e-5
    la = pl.s2(p, r[:5], method="lines", n_lines=10_000, seed=1, backend="numpy")
    lb = pl.s2(p, r[:5], method="lines", n_lines=10_000, seed=1, backend="cupy")
    assert np.abs(la - lb).max() <= 2e-4            # same points; boundary ties at most

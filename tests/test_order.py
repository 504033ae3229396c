"""Hexatic order psi6 of periodic centres."""

from __future__ import annotations

import numpy as np
import pytest

import pipeline as pl
from pipeline.order import psi6, psi6_field, psi6_local


def _lattice(nx: int, ny: int):
    """Triangular lattice of nx x ny sites filling a square box (ny ~ nx 2/sqrt 3, rows
    squeezed by < 0.5 % so that it is periodic)."""
    box = float(nx)
    dy = box / ny
    x = np.array([(i + 0.5 * (j % 2)) for j in range(ny) for i in range(nx)], float)
    y = np.array([j * dy for j in range(ny) for _ in range(nx)], float)
    return x, y, box


def test_triangular_lattice_is_ordered():
    x, y, box = _lattice(26, 30)
    f = psi6_field(x, y, box)
    assert abs(f.mean()) > 0.98
    assert np.abs(f).min() > 0.97


def test_random_points_are_disordered():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 50, 2000), rng.uniform(0, 50, 2000)
    f = psi6_field(x, y, 50.0)
    assert abs(f.mean()) < 5.0 / np.sqrt(2000)
    assert 0.2 < np.abs(f).mean() < 0.6


def test_invariant_under_periodic_shift_and_global_rotation_phase():
    x, y, box = _lattice(26, 30)
    rng = np.random.default_rng(1)
    x = x + rng.normal(0, 0.05, x.size)
    y = y + rng.normal(0, 0.05, y.size)
    a = psi6_field(x, y, box)
    b = psi6_field(x + 0.37 * box, y - 1.7 * box, box)
    assert abs(abs(a.mean()) - abs(b.mean())) < 1e-12


def test_psi6_of_a_packing():
    p = pl.pack(pl.Disk(d_eq=5.0), 0.3, box=40.0, packing="impenetrable", seed=1)
    v = psi6(p)
    assert isinstance(v, float) and 0.0 <= v <= 1.0
    assert 0.0 <= psi6_local(p) <= 1.0
    assert v <= psi6_local(p) + 1e-12


def test_large_n_uses_a_band_of_images():
    x, y, box = _lattice(60, 69)
    assert x.size > 2000
    assert abs(psi6_field(x, y, box).mean()) > 0.95


@pytest.mark.parametrize("n", [0, 1, 2])
def test_too_few_points(n):
    assert np.isnan(psi6_field(np.zeros(n), np.zeros(n), 10.0)).all()

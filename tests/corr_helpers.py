"""Configurations for the correlation and theory tests, built here (not by pipeline.packing).

- :func:`boolean_realization`: N = round(-ln(1 - φ) L²/A) independent uniform poses (the
  fixed-N Boolean model of pipeline.theory, unconditioned);
- :func:`rsa`: random sequential addition of non-overlapping particles, exact for polygons
  (separating-axis test on the vertices) and conservative for curved shapes (SAT on the
  circumscribed polygon, so the true shapes never overlap).
"""

from __future__ import annotations

import math

import numpy as np

import pipeline as pl
from pipeline.geometry import sat_overlap, transform


def boolean_count(shape, phi: float, box: float) -> int:
    return int(round(-math.log(1.0 - phi) * box**2 / shape.area))


def boolean_realization(shape, phi: float, box: float, rng: np.random.Generator) -> pl.Packing:
    n = boolean_count(shape, phi, box)
    return pl.Packing(shape, rng.uniform(0, box, n), rng.uniform(0, box, n),
                      rng.uniform(0, 2 * np.pi, n), box, phi=math.nan)


def rsa(shape, box: float, phi: float, seed: int, max_tries: int = 200_000) -> pl.Packing:
    rng = np.random.default_rng(seed)
    poly = shape.polygon() if shape.family == "polygon" else shape.polygon(64, "circumscribed")
    target = int(round(phi * box**2 / shape.area))
    xs, ys, az = [], [], []
    reach = 2.0 * shape.circumradius * 1.01
    for _ in range(max_tries):
        if len(xs) == target:
            break
        x, y, a = rng.uniform(0, box), rng.uniform(0, box), rng.uniform(0, 2 * np.pi)
        if xs:
            dx = np.asarray(xs) - x
            dy = np.asarray(ys) - y
            dx -= box * np.round(dx / box)
            dy -= box * np.round(dy / box)
            near = np.hypot(dx, dy) < reach
            k = int(near.sum())
            if k:
                P = transform(np, poly, np.zeros(k), np.zeros(k), np.full(k, a))
                Q = transform(np, poly, dx[near], dy[near], np.asarray(az)[near])
                if sat_overlap(np, P, Q).any():
                    continue
        xs.append(x)
        ys.append(y)
        az.append(a)
    return pl.Packing(shape, np.asarray(xs), np.asarray(ys), np.asarray(az), box)

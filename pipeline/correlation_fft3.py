"""FFT estimator of the three-point function S3(r1, r2, θ) (used by :func:`pipeline.s3`).

For a triangle with common vertex A, ``B = A + r1 e_ψ`` and ``C = A + r2 e_{ψ+θ}``,

    S3 = (1/2π) ∮ dψ  U_ψ(r2 e_{ψ+θ}),     U_ψ(w) = (1/n²) Σ_p T_ψ(p) I(p + w),
    T_ψ(p) = I(p) I(p + r1 e_ψ).

``I(p + r1 e_ψ)`` at the pixel centres is the raster of the particles shifted by ``-r1 e_ψ``
(exact: no interpolation of the second vertex), and one FFT correlation of ``T_ψ`` with ``I``
gives ``U_ψ`` at every lattice lag, i.e. every third vertex at once, for all r2 and θ.

``U_ψ`` has cone-shaped kinks where C meets A (``w = 0``, on the lattice) and where C meets B
(``w = r1 e_ψ``, off the lattice). The same ``U_ψ`` also serves the triangle of orientation
``ψ - π`` with B placed on the lattice: ``U_ψ(r1 e_ψ - r2 e_{ψ+θ})`` (put ``p = B``). For each
(r1, r2, θ) we use the placement whose lattice kink is the nearer one to C (A when
``r2 <= |BC|``), so both degeneracies are exact on the raster: ``S3(r, 0, θ)`` reads ``U(0)
= <T_ψ>`` (the exact directional S2) and ``S3(r, r, 0)`` likewise. Off-lattice values use
bilinear interpolation with the cones at both kinks subtracted (slope from ``U``'s neighbours
of 0, :func:`pipeline.correlation.cone_slope`) and added back exactly: the S2 interpolation's
first pass; the remaining bias is ``(h²/12) ∇²U`` of the smooth remainder, ~5e-5 at 32 px
per d_eq.

Orientations: ``n_orientations`` angles ``ψ_k = 2π (k + 1/2) / M`` (M even, so the set is
closed under ψ → ψ + π, which the B placement needs). The ψ-average of a fixed configuration
changes on the angular scale ``d_eq / max(r1, r2)``; measured on non-overlapping pentagons
(box 100, φ 0.4) against 512 orientations, the largest difference over r2 <= 2 d_eq and
θ in {10, 60, 120} was 1.3e-3 with 16 orientations, 2.1e-4 with 32, 4.5e-5 with 64 and 1e-5
with 128, for r1 up to 4 d_eq: 64 is the default. Cost per (r1, ψ): one re-rasterization and
two FFTs of the ``n x n`` grid (32 x 32 x 16 at box 100, 640², 64 orientations: 35 s on
2 CPU cores).
"""

from __future__ import annotations

import math

import numpy as np

from .correlation import (
    _phase_image,
    autocorrelation,
    cone_slope,
    cross_correlation,
    interpolate,
    ring_average,
)
from .raster import coverage

__all__ = ["s3_fft"]


def _shifted_images(xp, pack, n: int, phase: str, dxs, dys):
    """float64 indicators (B, n, n) of the configuration shifted by each ``(dxs[k], dys[k])``.

    The same images as ``_phase_image`` one by one (identical arithmetic per particle), in
    one stacked raster pass: on a GPU ~180 array operations per batch instead of per image.
    """
    B, N = len(dxs), pack.n_particles
    x = (pack.x[None, :] + np.asarray(dxs, dtype=np.float64)[:, None]).reshape(-1)
    y = (pack.y[None, :] + np.asarray(dys, dtype=np.float64)[:, None]).reshape(-1)
    angle = np.broadcast_to(pack.angle, (B, N)).reshape(-1)
    layer = np.repeat(np.arange(B), N)
    img = coverage(xp, pack.shape, x, y, angle, pack.box, n, layer=layer, layers=B) > 0
    if phase == "matrix":
        img = ~img
    return img.astype(xp.float64)


def s3_fft(xp, pack, n: int, r1: np.ndarray, r2: np.ndarray, theta_deg: np.ndarray,
           phase: str = "particle", n_orientations: int = 64, batch: int = 8,
           offset=(0.0, 0.0)):
    """S3 on an ``n x n`` raster; returns an ``xp`` array (len r1, len r2, len theta).

    Parameters
    ----------
    xp : module
    pack : Packing
    n : int
        Raster side (pixels), already validated.
    r1, r2 : ndarray
        Side lengths (box units), validated.
    theta_deg : ndarray
        Angles between the sides (degrees).
    phase : {"particle", "matrix"}
    n_orientations : int
        Even number of triangle orientations ψ.
    batch : int
        Orientations per stacked FFT.
    offset : (float, float)
        Sub-pixel translation of the configuration (box units) relative to the grid.
    """
    box = pack.box
    h = box / n
    ox, oy = float(offset[0]), float(offset[1])
    img = _phase_image(xp, pack, n, phase, ox, oy)
    F_img = xp.fft.rfft2(img)
    th = np.radians(theta_deg)
    nb, nt = r2.shape[0], th.shape[0]
    out = []
    psi_all = 2.0 * np.pi * (np.arange(n_orientations) + 0.5) / n_orientations
    auto = None
    for a in r1:
        if a == 0.0:
            # A = B: S3(0, r2, θ) = S2(r2) for every θ; the S2 estimator itself
            if auto is None:
                auto = autocorrelation(xp, img)
            s2v = ring_average(xp, auto, xp.asarray(r2 / h))
            out.append(xp.broadcast_to(s2v[:, None], (nb, nt)))
            continue
        # |BC| for every (r2, θ): the placement with B on the lattice where C is nearer to B
        bc = np.sqrt(np.maximum(a * a + r2[:, None] ** 2 - 2 * a * r2[:, None] * np.cos(th), 0))
        use_b = (bc < r2[:, None]).reshape(-1)                              # (nb*nt,)
        acc = xp.zeros(nb * nt, dtype=xp.float64)
        for k0 in range(0, n_orientations, batch):
            psi = psi_all[k0 : k0 + batch]
            T = img[None] * _shifted_images(xp, pack, n, phase,
                                            [ox - a * math.cos(p) for p in psi],
                                            [oy - a * math.sin(p) for p in psi])
            U = cross_correlation(xp, T, F_img)                              # (B, n, n)
            c = cone_slope(xp, U)[:, None]                                   # (B, 1)
            # third vertex C relative to the lattice vertex, in pixels: (B, nb*nt)
            ang = psi[:, None, None] + th[None, None, :]                     # (B, 1, nt)
            cx = (r2[None, :, None] * np.cos(ang)).reshape(len(psi), -1)
            cy = (r2[None, :, None] * np.sin(ang)).reshape(len(psi), -1)
            bx = (a * np.cos(psi))[:, None]
            by = (a * np.sin(psi))[:, None]
            wx = np.where(use_b[None, :], bx - cx, cx) / h
            wy = np.where(use_b[None, :], by - cy, cy) / h
            ax_, ay_ = xp.asarray(bx / h), xp.asarray(by / h)               # the other kink

            def cones(dx, dy, c=c, ax_=ax_, ay_=ay_):
                return -c * (xp.sqrt(dx * dx + dy * dy)
                             + xp.sqrt((dx - ax_) ** 2 + (dy - ay_) ** 2))

            vals = interpolate(xp, U, xp.asarray(wx), xp.asarray(wy), cones)
            acc = acc + vals.sum(axis=0)
        out.append((acc / n_orientations).reshape(nb, nt))
    return xp.stack(out)

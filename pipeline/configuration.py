"""A configuration of identical particles in a periodic square box (data only)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .errors import InvalidParameter
from .raster import area_fraction
from .shapes import Shape

__all__ = ["Packing"]


@dataclass(frozen=True, eq=False)
class Packing:
    """Poses of ``N`` identical particles in the periodic box ``[0, box)^2``.

    Parameters
    ----------
    shape : Shape
        The particle shape (all particles are congruent).
    x, y : array_like, shape (N,)
        Centres (box units); wrapped into ``[0, box)``.
    angle : array_like, shape (N,)
        Orientations (radians, counter-clockwise).
    box : float
        Side of the periodic square.
    phi : float, optional
        Measured particle fraction S1. When omitted it is measured at construction
        (:func:`pipeline.raster.area_fraction`: a fine raster, error bound in its docstring).
    info : mapping, optional
        What the packer reports (steps, attempts, error bound of ``phi``, ...).

    Notes
    -----
    Arrays are stored as read-only float64 NumPy arrays on the host.
    """

    shape: Shape
    x: np.ndarray
    y: np.ndarray
    angle: np.ndarray
    box: float = 100.0
    phi: float | None = None
    info: Mapping = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.shape, Shape):
            raise InvalidParameter("shape", self.shape, "must be a pipeline shape")
        try:
            box = float(self.box)
        except (TypeError, ValueError):
            raise InvalidParameter("box", self.box, "must be a number") from None
        if not math.isfinite(box) or box <= 0:
            raise InvalidParameter("box", self.box, "must be a finite number > 0")
        if box <= 2.0 * self.shape.circumradius:
            raise InvalidParameter(
                "box",
                self.box,
                f"must exceed the particle diameter {2 * self.shape.circumradius:.4g}",
            )
        arrays = {}
        for name in ("x", "y", "angle"):
            a = np.array(getattr(self, name), dtype=np.float64).reshape(-1)
            if not np.all(np.isfinite(a)):
                raise InvalidParameter(name, "array", "must hold finite numbers only")
            arrays[name] = a
        if not len(arrays["x"]) == len(arrays["y"]) == len(arrays["angle"]):
            raise InvalidParameter(
                "x, y, angle", tuple(len(a) for a in arrays.values()), "must have equal lengths"
            )
        arrays["x"] = np.mod(arrays["x"], box)
        arrays["y"] = np.mod(arrays["y"], box)
        arrays["angle"] = np.mod(arrays["angle"], 2.0 * np.pi)
        for name, a in arrays.items():
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        object.__setattr__(self, "box", box)
        if self.phi is None:
            phi = area_fraction(self.shape, arrays["x"], arrays["y"], arrays["angle"], box)
            object.__setattr__(self, "phi", float(phi))
        object.__setattr__(self, "info", dict(self.info))

    @property
    def n_particles(self) -> int:
        """Number of particles N."""
        return int(self.x.shape[0])

    @property
    def number_density(self) -> float:
        """Particles per unit area ``N / box^2``."""
        return self.n_particles / self.box**2

    @property
    def nominal_fraction(self) -> float:
        """``N A / box^2``: the fraction if no particles overlapped."""
        return self.n_particles * self.shape.area / self.box**2

    def __repr__(self) -> str:
        return (
            f"Packing({self.shape.label}, N={self.n_particles}, box={self.box:g}, "
            f"phi={self.phi:.6f})"
        )

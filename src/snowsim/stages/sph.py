"""The SPH discretisation shared by every stage, the cell sort and neighbour search, the pair gradients.

``SPHParams`` is the one record every force family reads: the particle
spacing and support radius, the snow particle's mass (calibrated so that a
cubic lattice of the spacing has the rest density exactly), the rest density,
the kernel constants, gravity and the domain box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics import sph_kernels_mueller2003 as kern
from ..physics.neighbours_grid import NeighbourGrid
from ..schema import WALL_FACES
from .base import Stage, StepData


@dataclass(frozen=True)
class SPHParams:
    """Discretisation and domain (static).

    real: floating type of the particle state (simulation.precision); spacing: s [m]; h: support
    radius s * snow.smoothing_ratio [m]; radius: contact radius s/2 [m]; mass: snow particle mass
    [kg] (``kern.lattice_mass``); rho0: rest density [kg/m^3]; poly6_coef [1/m^9]; grad_coef
    [1/m^6]: kernel factors; gravity: [m/s^2], shape (3,); lo, hi: domain corners [m], shape
    (3,); walled: shape (6,) int8, 1 where face x-, x+, y-, y+, z-, z+ is a wall.
    """

    real: type
    spacing: float
    h: float
    radius: float
    mass: float
    rho0: float
    poly6_coef: float
    grad_coef: float
    gravity: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    walled: np.ndarray

    @classmethod
    def from_config(cls, c: dict) -> SPHParams:
        sim, dom, snow = c["simulation"], c["domain"], c["snow"]
        real = np.float32 if sim["precision"] == "float32" else np.float64
        s = snow["spacing"]
        h = s * snow["smoothing_ratio"]
        return cls(real=real, spacing=s, h=h, radius=0.5 * s, mass=kern.lattice_mass(snow["density"], s, h),
                   rho0=snow["density"], poly6_coef=kern.poly6_coef(h), grad_coef=kern.spiky_grad_coef(h),
                   gravity=np.asarray(sim["gravity"], dtype=real), lo=np.asarray(dom["min"], dtype=real),
                   hi=np.asarray(dom["max"], dtype=real),
                   walled=np.array([f in dom["walls"] for f in WALL_FACES], dtype=np.int8))


def pair_buffer(buf, pairs: int):
    """buf, or a zeroed (pairs, 3) array of its type where buf has fewer rows than the neighbour
    list's pairs (per-pair buffers are allocated at 40 n rows and grow with the list)."""
    return buf if buf.shape[0] >= pairs else np.zeros((pairs, 3), dtype=buf.dtype)


class CellSort(Stage):
    """Permute every field that follows the sort into neighbour-grid cell order, then build the
    neighbour list (``step.nbr_start``, ``step.nbr``); see ``physics.neighbours_grid``."""

    name = "cell_sort"

    def __init__(self, sph: SPHParams):
        self.sph = sph

    def allocate(self, n, real):
        self.grid = NeighbourGrid(self.sph.lo, self.sph.hi, self.sph.h, n, real)
        self._scratch: dict[str, np.ndarray] = {}

    def apply(self, state, step: StepData):
        perm = self.grid.sort(state.x)
        if self.grid.moved:  # 0: every particle is in its slot already (heat-drop at rest: every step)
            state.permute(perm, self._scratch)  # the buffers swap roles
        step.nbr_start, step.nbr = self.grid.build(state.x)


class PairGradients(Stage):
    """grad_w = V_j grad W_ij per neighbour pair (``kern.pair_gradients``), shared by pressure, the
    velocity gradient and the stress divergence.  With ``split`` (viscosity and bodies both
    present) also the viscosity's copy with snow-object pairs zeroed (``step.grad_v``)."""

    name = "pair_gradients"

    def __init__(self, sph: SPHParams, split: bool):
        self.sph, self.split = sph, split

    def allocate(self, n, real):
        self._grad_w = np.zeros((40 * n, 3), dtype=real)  # grows with the neighbour list
        self._grad_v = np.zeros((40 * n if self.split else 0, 3), dtype=real)

    def apply(self, state, step: StepData):
        self._grad_w = pair_buffer(self._grad_w, step.nbr.shape[0])
        if self.split and self._grad_v.shape[0] < self._grad_w.shape[0]:
            self._grad_v = np.zeros_like(self._grad_w)
        sph = self.sph
        kern.pair_gradients(state.x, state.m, state.rho, state.phase, step.nbr_start, step.nbr, sph.h,
                            sph.grad_coef, self.split, self._grad_w, self._grad_v)
        step.grad_w = self._grad_w
        step.grad_v = self._grad_v if self.split else self._grad_w

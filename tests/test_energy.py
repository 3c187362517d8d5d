"""Energy of a closed system: a collapsing column may only lose kinetic + potential energy.

A Newtonian column (yield stress 0, n = 1, mu = 4e-4 Pa s; a = 0.1 m wide, 2a high, in a
0.05 m slab between free-slip walls, tank 6a long; heat and sintering off) collapses under
gravity.  With no inflow of energy, E(t) = sum 1/2 m v^2 + m g z must not rise above E(0); the
internal (compression) energy k (rho - rho_0)^2 / (2 rho_0) per volume is below 1e-3 J here and
is left out.  Tolerance: a rise of at most 0.5 % of the potential energy released by
t sqrt(2 g / a) = 2, at 512 and 1,000 particles (4,096 with the slow tests) and two time-step
factors, for the explicit and the implicit (backward Euler) pressure.
The largest speed must stay below the free fall of the column's top, 2 sqrt(2 g a) = 2.8 m/s.

``snow.pressure_force = "conservative"`` (the default; physics/pressure_conservative.py) is the
gradient of the energy the poly6 density defines, walls included; Müller's spiky-gradient force
gains energy exponentially here (explicit: +0.07 J at 1,000 particles, +0.65 J at 8,000, where
0.15-0.19 J of potential energy is released; implicit: +0.004 J and +0.012 J;
benchmarks/energy_collapse.py).
"""

import math

import numpy as np
import pytest
from helpers import read_frames, scene

import snowsim

A, G = 0.1, 9.81

COLLAPSE = {
    "name": "collapse",
    "simulation": {"duration": 0.143, "fps": 100},  # t sqrt(2 g / a) = 2.0
    "domain": {"min": [0.0, 0.0, 0.0], "max": [6 * A, 0.05, 3 * A], "walls": ["x-", "x+", "y-", "y+", "z-"],
               "wall": {"friction": 0.0, "tangential_damping_ratio": 0.0}},
    "snow": {"density": 400.0, "stiffness": 900.0, "pressure_force": "conservative",
             "viscosity": {"yield_stress": 0.0, "flow_index": 1.0, "consistency": 4e-4}},
    "heat": {"enabled": False},
    "sintering": {"enabled": False},
    "regions": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [A, 0.05, 2 * A]}],
}


@pytest.mark.parametrize("solver, spacing, cfl", [
    ("explicit", 0.0125, 0.4), ("explicit", 0.0125, 0.2), ("explicit", 0.01, 0.4),
    ("implicit", 0.0125, 0.4), ("implicit", 0.0125, 0.2), ("implicit", 0.01, 0.4),
    pytest.param("explicit", 0.00625, 0.4, marks=pytest.mark.slow),
    pytest.param("implicit", 0.00625, 0.4, marks=pytest.mark.slow)])
def test_collapse_never_gains_energy(tmp_path, solver, spacing, cfl):
    sc = scene({"snow": {"spacing": spacing}, "simulation": {"cfl": cfl, "pressure_solver": solver}}, base=COLLAPSE)
    snowsim.Simulation(sc).run(out=str(tmp_path), progress=False, checkpoint_every=0)
    m = 400.0 * spacing ** 3
    e, vmax = [], 0.0
    for f in read_frames(tmp_path):
        v, z = f["v"].astype(np.float64), f["x"][:, 2].astype(np.float64)
        e.append((0.5 * m * (v * v).sum(), m * G * z.sum()))
        vmax = max(vmax, float(np.sqrt((v * v).sum(1)).max()))
    e = np.array(e)
    total = e.sum(1)
    released = e[0, 1] - e[-1, 1]
    assert released > 0.15  # the column did collapse (about 0.19 J)
    assert (total - total[0]).max() <= 0.005 * released, (total - total[0]).max()
    assert total[-1] - total[0] > -0.1 * released  # and it is not just damped away
    assert vmax < 2 * math.sqrt(2 * G * A)

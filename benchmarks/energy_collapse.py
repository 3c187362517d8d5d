"""Energy of a collapsing Newtonian column (the check of issue 17): does the scheme gain energy?

usage: python benchmarks/energy_collapse.py [--spacing 0.005] [--pressure-solver explicit] [--cfl 0.4]
                                            [--pressure-force conservative] [--threads 1] [--out DIR]

A column a = 0.1 m wide, 2a high, in a 0.05 m slab between free-slip walls (friction 0, no
tangential damping), tank 6a long; yield stress 0, flow index 1, consistency 4e-4 Pa s,
rho_0 = 400, stiffness 900; heat and sintering off.  Run to t sqrt(2 g / a) = 2.1, frames at
200 fps.  Prints kinetic + potential energy E = sum 1/2 m v^2 + m g z against its start (a
closed system may only lose energy), the potential energy released, the largest speed (the
collapse can give at most about 2 sqrt(2 g a) = 2.8 m/s) and the surge front x_max / a at
t sqrt(2 g / a) = 2, as JSON.  m = rho_0 s^3 for every particle (the ratios do not depend on it).
"""

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np

A = 0.1  # column width [m]
G = 9.81


def scene(spacing: float, solver: str, cfl: float, force: str = "conservative") -> dict:
    return {
        "name": "collapse", "description": "Newtonian column collapse (energy check)",
        "simulation": {"duration": 0.15, "fps": 200, "pressure_solver": solver, "cfl": cfl},
        "domain": {"min": [0.0, 0.0, 0.0], "max": [6 * A, 0.05, 3 * A], "walls": ["x-", "x+", "y-", "y+", "z-"],
                   "wall": {"friction": 0.0, "tangential_damping_ratio": 0.0}},
        "snow": {"density": 400.0, "spacing": spacing, "stiffness": 900.0, "pressure_force": force,
                 "viscosity": {"yield_stress": 0.0, "flow_index": 1.0, "consistency": 4e-4}},
        "heat": {"enabled": False}, "sintering": {"enabled": False},
        "regions": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [A, 0.05, 2 * A]}],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.005, help="0.01: 1,000 particles; 0.005: 8,000")
    ap.add_argument("--pressure-solver", default="explicit", choices=("explicit", "implicit"))
    ap.add_argument("--cfl", type=float, default=0.4)
    ap.add_argument("--pressure-force", default="conservative", choices=("conservative", "symmetric", "mueller2003"))
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, help="keep the run here (default: a temporary folder)")
    a = ap.parse_args()
    import snowsim
    from snowsim import threads
    from snowsim.output import list_frames, read_frame

    threads.configure(threads=a.threads)
    cfg = scene(a.spacing, a.pressure_solver, a.cfl, a.pressure_force)
    sc = snowsim.Scene(snowsim.scene.validate(cfg, "<collapse>"), "<collapse>")
    with tempfile.TemporaryDirectory() as tmp:
        out = a.out or Path(tmp) / "run"
        summary = snowsim.Simulation(sc).run(out=str(out), progress=False, overwrite=True)
        m = sc.config["snow"]["density"] * a.spacing ** 3
        rows = []
        for f in list_frames(out):
            fr = read_frame(f)
            v, x = fr["v"].astype(np.float64), fr["x"].astype(np.float64)
            rows.append((float(fr["time"]), 0.5 * m * (v * v).sum(), m * G * x[:, 2].sum(),
                         float(np.sqrt((v * v).sum(1)).max()), float(x[:, 0].max())))
    e = np.array(rows)
    energy = e[:, 1] + e[:, 2]
    tau = e[:, 0] * math.sqrt(2 * G / A)
    k = int(np.argmin(abs(tau - 2.0)))
    print(json.dumps({
        "particles": summary["particles"]["total"], "pressure_solver": a.pressure_solver,
        "pressure_force": a.pressure_force, "cfl": a.cfl,
        "steps": summary["steps"],
        "energy_gain_max_J": float((energy - energy[0]).max()),
        "energy_change_at_tau2_J": float(energy[k] - energy[0]),
        "potential_released_at_tau2_J": float(e[0, 2] - e[k, 2]),
        "kinetic_at_tau2_J": float(e[k, 1]),
        "max_speed_m_s": float(e[:, 3].max()), "speed_bound_m_s": 2 * math.sqrt(2 * G * A),
        "front_at_tau2_over_a": float(e[k, 4] / A),
        "energy_change_J": [round(float(x), 5) for x in energy - energy[0]],
    }, indent=1))


if __name__ == "__main__":
    main()

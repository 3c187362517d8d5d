"""Does the yield stress hold?  A Bingham cube slumping on a floor (the check of issue 17, part 3).

usage: python benchmarks/bingham_block.py [--spacing 0.0125] [--yield-stress 314] [--duration 0.4]
                                          [--set KEY=VALUE ...] [--threads 2]

A cube H = 0.2 m on a z- floor (friction 0.6), rho_0 = 400, Bingham (flow index 1,
consistency 1 Pa s, papanastasiou, viscosity cap 1e5 Pa s), heat and sintering off, released
at rest.  tau_0 / (rho_0 g H) = 0.2 at 157 Pa, 0.4 at 314 Pa.  The quasi-static slump of a
cylinder (Pashias & Boger 1996) is s/H = 1 - 2 tau' (1 - ln 2 tau'): 0.234 at tau' = 0.2 and
0.021 at 0.4; a material that yields at tau_0 comes to rest.  Prints the slump (drop of the
99th-percentile height over H), the 90th-percentile speed at the end (creep), and the height
every 0.1 s, as JSON.  --set takes the scene's key paths (docs/scene-format.md, "Key paths"),
e.g. --set simulation.pressure_solver=implicit --set domain.wall.tangential_damping_ratio=20.
"""

import argparse
import json
import math
import tempfile
import tomllib

import numpy as np

H = 0.2  # cube edge [m]
G = 9.81


def scene(spacing: float, tau0: float, duration: float) -> dict:
    return {
        "name": "bingham-block", "description": "Bingham cube slump (yield check)",
        "simulation": {"duration": duration, "fps": 20},
        "domain": {"min": [-0.3, -0.3, 0.0], "max": [0.3, 0.3, 0.3], "walls": ["z-"], "wall": {"friction": 0.6}},
        "snow": {"density": 400.0, "spacing": spacing, "temperature": -10.0,
                 "viscosity": {"yield_stress": tau0, "flow_index": 1.0, "consistency": 1.0, "max_viscosity": 1e5}},
        "heat": {"enabled": False}, "sintering": {"enabled": False},
        "regions": [{"shape": "box", "min": [-H / 2, -H / 2, 0.0], "max": [H / 2, H / 2, H]}],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.0125, help="0.02: 1,000 particles; 0.0125: 4,096; 0.01: 8,000")
    ap.add_argument("--yield-stress", type=float, default=314.0, help="tau_0 [Pa]")
    ap.add_argument("--duration", type=float, default=0.4)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scene key (TOML value)")
    ap.add_argument("--threads", type=int, default=None)
    a = ap.parse_args()
    import snowsim
    from snowsim import threads
    from snowsim.output import list_frames, read_frame

    threads.configure(threads=a.threads)
    cfg = scene(a.spacing, a.yield_stress, a.duration)
    for item in a.set:
        key, _, text = item.partition("=")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        snowsim.scene.set_key(cfg, key, value)
    sc = snowsim.Scene(snowsim.scene.validate(cfg, "<bingham-block>"), "<bingham-block>")
    with tempfile.TemporaryDirectory() as tmp:
        summary = snowsim.Simulation(sc).run(out=tmp, progress=False)
        rows = []
        for f in list_frames(tmp):
            fr = read_frame(f)
            z = fr["x"][:, 2].astype(np.float64)
            v = np.linalg.norm(fr["v"].astype(np.float64), axis=1)
            rows.append((float(fr["time"]), float(np.percentile(z, 99)), float(np.percentile(v, 90))))
    tau = a.yield_stress / (400.0 * G * H)
    theory = 1 - 2 * tau * (1 - math.log(2 * tau)) if 2 * tau < 1 else 0.0
    print(json.dumps({
        "particles": summary["particles"]["total"], "steps": summary["steps"], "set": a.set,
        "tau0_over_rho_g_H": round(tau, 4), "slump_over_H": round((rows[0][1] - rows[-1][1]) / H, 4),
        "quasi_static_cylinder_slump_over_H": round(theory, 4),
        "speed_p90_end_m_s": round(rows[-1][2], 5),
        "height_every_0.1s_m": [round(r[1], 4) for r in rows[::2]],
    }))


if __name__ == "__main__":
    main()

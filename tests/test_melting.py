"""Melting, refreezing and wet snow (melting.enabled; physics.phase_change_enthalpy).

Closed forms: the enthalpy relation and the Clausius-Clapeyron melting point,
the one-phase Stefan problem (Neumann's similarity solution), energy
conservation of an insulated box, and the wet-snow relations at their ends.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import snowsim
from snowsim.physics import OBJECT, SNOW, WATER
from snowsim.physics import phase_change_enthalpy as pce
from snowsim.physics import sph_kernels_mueller2003 as kern

C_I, C_W, L = 2100.0, 4186.0, 3.34e5


def _phase_change(h, p, w0=None, r0=None):
    """One zero-length phase_change call on snow particles of enthalpy h at pressure p."""
    n = len(h)
    h = np.asarray(h, dtype=np.float64).copy()
    T, t_melt = np.zeros(n), np.zeros(n)
    w = np.zeros(n) if w0 is None else np.asarray(w0, dtype=np.float64).copy()
    r = np.zeros(n) if r0 is None else np.asarray(r0, dtype=np.float64).copy()
    phase = np.full(n, SNOW, dtype=np.int8)
    slope = 7.4e-8 * 10.0
    pce.phase_change(h, np.zeros(n), 0.0, np.asarray(p, dtype=np.float64), phase, np.full(n, C_I), 0.0, slope, C_I,
                     C_W, L, T, w, r, t_melt)
    return T, w, r, t_melt, phase


def test_enthalpy_relation_unloaded():
    """T = h / c_i below the melting point (w = 0), T = 0 while w = h / L rises, then T = (h - L) / c_w."""
    h = np.array([-2100.0 * 5, -1e-3, 0.0, 0.25 * L, L, L + 4186.0 * 3])
    T, w, _, t_melt, phase = _phase_change(h, np.zeros(6))
    assert np.allclose(T, [-5.0, -1e-3 / C_I, 0.0, 0.0, 0.0, 3.0])
    assert np.allclose(w, [0.0, 0.0, 0.0, 0.25, 1.0, 1.0])
    assert w[0] == 0.0 and w[1] == 0.0  # no melting below the melting point, exactly
    assert list(phase) == [SNOW, SNOW, SNOW, SNOW, WATER, WATER]
    assert np.all(t_melt == 0.0)


def test_melting_point_falls_with_pressure_by_the_clausius_clapeyron_slope():
    """T_m(p) = T_m0 - beta f_c p, beta = 7.4e-8 K/Pa (0.074 K/MPa), f_c = 10: ice at -0.05 °C is dry
    unloaded and at 50 kPa (T_m = -0.037 °C), and melts at 100 kPa (T_m = -0.074 °C) by
    w = c_i (T - T_m) / L."""
    h = np.full(4, -0.05 * C_I)
    p = np.array([0.0, 5e4, 1e5, -1e5])  # tension does not raise the melting point
    T, w, _, t_melt, _ = _phase_change(h, p)
    assert np.allclose(t_melt, [0.0, -0.037, -0.074, 0.0], rtol=1e-12, atol=1e-15)
    assert w[0] == 0.0 and w[1] == 0.0 and w[3] == 0.0
    assert w[2] == pytest.approx(C_I * (-0.05 + 0.074) / L, rel=1e-9)
    assert T[2] == pytest.approx(-0.074, rel=1e-12)
    # unloading refreezes it: what froze is counted as refrozen
    T2, w2, r2, _, _ = _phase_change(h[2:3], [0.0], w0=w[2:3])
    assert w2[0] == 0.0 and r2[0] == pytest.approx(w[2], rel=1e-12) and T2[0] == pytest.approx(-0.05)


def test_refrozen_fraction_follows_freezing_and_melting():
    """r grows by what w loses; melting removes refrozen ice in proportion to the ice: r (1 - w') / (1 - w)."""
    _, w, r, _, _ = _phase_change([0.2 * L], [0.0], w0=[0.6], r0=[0.1])
    assert w[0] == pytest.approx(0.2) and r[0] == pytest.approx(0.1 + 0.4)
    _, w, r, _, _ = _phase_change([0.6 * L], [0.0], w0=[0.2], r0=[0.5])
    assert w[0] == pytest.approx(0.6) and r[0] == pytest.approx(0.5 * 0.4 / 0.8)
    _, w, r, _, _ = _phase_change([2.0 * L], [0.0], w0=[0.5], r0=[0.5])
    assert w[0] == 1.0 and r[0] == 0.0


def test_wet_relations_at_their_ends():
    """s(0) = 1, s(1) = 0 (water has no yield stress); g(0) = 1, g(w_p) = 1 + A, g(w_sl) = 0."""
    assert pce.softening(0.0, 0.05) == pytest.approx(1.0)
    assert pce.softening(1.0, 0.05) == 0.0
    assert pce.softening(0.05, 0.05) == pytest.approx(math.exp(-1.0), rel=1e-6)
    assert pce.wet_bonding(0.0, 0.05, 2.0, 0.3) == 1.0
    assert pce.wet_bonding(0.05, 0.05, 2.0, 0.3) == pytest.approx(3.0 * (1 - 0.05 / 0.3))
    assert pce.wet_bonding(0.3, 0.05, 2.0, 0.3) == 0.0
    # the wet yield law: water is Newtonian with mu_w, refrozen snow is (1 + H r) times as viscous
    gradv = np.zeros((3, 9))
    gradv[:, 1] = 2.0  # simple shear, gamma = 2 1/s
    w = np.array([1.0, 0.0, 0.0])
    r = np.array([0.0, 0.0, 0.5])
    phase = np.array([WATER, SNOW, SNOW], dtype=np.int8)
    sigma, eta = np.zeros(3), np.zeros(3)
    pce.wet_strength(w, r, phase, 0.05, 3.0, sigma)
    pce.eta_wet(gradv, 5.0, 0.6, 300.0, 100.0, 1e4, 1e-3, sigma, phase, eta)
    dry = 5.0 * 2.0 ** -0.4 + 300.0 * (1 - math.exp(-200.0)) / 2.0
    assert eta[0] == pytest.approx(1e-3)
    assert eta[1] == pytest.approx(1e-3 + dry)
    assert eta[2] == pytest.approx(1e-3 + 2.5 * dry)


def neumann_lambda(stefan: float) -> float:
    """The root of lam e^(lam^2) erf(lam) = St / sqrt(pi) (one-phase Stefan problem), by bisection."""
    lo, hi = 1e-9, 3.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid * math.exp(mid * mid) * math.erf(mid) < stefan / math.sqrt(math.pi):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def stefan_front(s: float, t_end: float, x_len: float, k: float = 2e-4, t_hot: float = 20.0, cells=(4, 4)) -> float:
    """Melted thickness [m] after t_end of ice at 0 °C whose face is held at t_hot, by the project's
    kernels on a cubic lattice of spacing s, x_len [m] long: periodic across (ghost layers copied
    every step), three fixed hot layers below x = 0, the far end insulated.  The face is at
    x = -s/2 (the hot particles' cells end there) and the thickness is s times the sum of the
    layers' mean liquid fraction."""
    ny, nz = cells
    g = 2  # ghost layers: the heat kernel reaches 2 s
    nx = int(x_len / s)
    dims = (nx + 3, ny + 2 * g, nz + 2 * g)
    ix, iy, iz = (a.ravel() for a in np.meshgrid(np.arange(-3, nx), np.arange(-g, ny + g), np.arange(-g, nz + g),
                                                 indexing="ij"))
    x = np.stack([ix, iy, iz], axis=1) * s
    n = len(x)
    # neighbour list (CSR): the lattice offsets within the heat kernel radius l = 2 s
    l = 2.0 * s  # noqa: E741
    lattice = np.stack([ix + 3, iy + g, iz + g], axis=1)
    cols = []
    offsets = [(a, b, c) for a in range(-2, 3) for b in range(-2, 3) for c in range(-2, 3) if a * a + b * b + c * c < 4]
    for off in offsets:
        q = lattice + np.asarray(off)
        ok = np.all((q >= 0) & (q < np.asarray(dims)), axis=1)
        cols.append(np.where(ok, np.ravel_multi_index(tuple(np.clip(q, 0, np.asarray(dims) - 1).T), dims), -1))
    cols = np.stack(cols, axis=1)
    nbr_start = np.concatenate([[0], np.cumsum((cols >= 0).sum(1))]).astype(np.int64)
    nbr = cols[cols >= 0].astype(np.int32)
    rho0 = 400.0
    m = np.full(n, kern.lattice_mass(rho0, s, l))
    rho = np.full(n, rho0)
    lam = np.full(n, rho0 * C_I * k)
    m_th = m.copy()
    c_p = np.full(n, C_I)
    phase = np.full(n, SNOW, dtype=np.int8)
    h, T, w, r, t_melt = (np.zeros(n) for _ in range(5))
    dhdt, expo = np.zeros(n), np.zeros(n)
    hot = ix < 0
    src = np.ravel_multi_index((ix + 3, iy % ny + g, iz % nz + g), dims)  # the periodic partner of each slot
    real = (iy >= 0) & (iy < ny) & (iz >= 0) & (iz < nz)
    lap = kern.visc_lap_coef(l)
    dt = 0.5 / (k / l**2 * 20.0)  # the heat limit of the stages (EnthalpyRate.limits)
    steps = int(math.ceil(t_end / dt))
    dt = t_end / steps
    h_hot = L + C_W * t_hot
    h[hot] = h_hot
    zero = np.zeros(n)
    pce.phase_change(h, dhdt, 0.0, zero, phase, c_p, 0.0, 0.0, C_I, C_W, L, T, w, r, t_melt)
    for _ in range(steps):
        pce.enthalpy_rate(x, m, rho, rho, T, lam, m_th, c_p, nbr_start, nbr, l, lap, rho0, 0.0, 1.0, 0.0, 0.0, expo,
                          dhdt)
        pce.phase_change(h, dhdt, dt, zero, phase, c_p, 0.0, 0.0, C_I, C_W, L, T, w, r, t_melt)
        h[hot] = h_hot
        h[:] = h[src]
        T[:] = T[src]
        w[:] = w[src]
    melted = w[real & ~hot].reshape(nx, ny, nz).mean(axis=(1, 2))
    assert melted[-3:].max() == 0.0  # the far end never melted: the column was long enough
    return float(melted.sum() * s)


def test_stefan_problem_front_against_neumann():
    """One-phase Stefan problem: ice at T_m = 0 °C melted from a face at T_h = 20 °C.  Neumann:
    X(t) = 2 lam sqrt(alpha_w t), lam e^(lam^2) erf(lam) = St / sqrt(pi), St = c_w (T_h - T_m) / L,
    alpha_w = rho_0 c_i k / (rho_0 c_w) (the conductivity rho_0 c_i k, water's heat capacity).
    Within 5 % at the finest spacing (X = 24 s), the error falling with the spacing."""
    k, t_hot, t_end = 2e-4, 20.0, 36.0
    lam = neumann_lambda(C_W * t_hot / L)
    exact = 2.0 * lam * math.sqrt(k * C_I / C_W * t_end)
    errors = []
    for s in (0.004, 0.0025, 0.0017):
        errors.append(abs(stefan_front(s, t_end, 1.5 * exact + 6 * s, k, t_hot) - exact) / exact)
    assert errors[-1] < 0.05, (exact, errors)
    assert errors[0] > errors[1] > errors[2], errors  # measured: 6.4 %, 4.4 %, 3.4 %


MELT = {"melting": {"enabled": True}, "heat": {"convection": 0.0, "air_temperature": 0.0},
        "simulation": {"pressure_solver": "implicit", "contact_solver": "implicit", "dt_max": 0.005}}


def _ball(**over):
    b = {"name": "ball", "shape": "sphere", "radius": 0.02, "position": [0.1, 0.1, 0.125], "density": 2700.0,
         "heat_capacity": 900.0, "temperature": 100.0, "conductivity": 1e-3}
    b.update(over)
    return b


def test_insulated_box_conserves_sensible_plus_latent_heat():
    """A hot ball on snow at 0 °C in a closed box without convection: the heat content sum m_th h
    (sensible heat of ball, ice and water, latent heat of the water) stays within 0.5 % of the heat
    the ball gives up, while that heat melts snow: ball -> L x melted mass + warming of the water."""
    sc = scene_with({**MELT, "snow": {"temperature": 0.0}, "bodies": [_ball()]})
    sim = snowsim.Simulation(sc)
    st = sim.state
    ball = st.phase == OBJECT
    e0 = pce.heat_content(st.h, st.m_th)
    e_ball0 = float((st.m_th[ball].astype(np.float64) * st.h[ball]).sum())
    drift = []
    for _ in range(4):
        sim.advance(0.075)
        drift.append(pce.heat_content(st.h, st.m_th) - e0)
    ball = st.phase == OBJECT
    given = e_ball0 - float((st.m_th[ball].astype(np.float64) * st.h[ball]).sum())
    mat = ~ball
    melted = float((st.m[mat].astype(np.float64) * st.w[mat]).sum())
    assert given > 1e3  # J: the ball has cooled
    assert max(abs(d) for d in drift) < 0.005 * given, (drift, given)
    assert melted * L == pytest.approx(given, rel=0.2)  # most of it went into melting (the rest warms water)
    assert melted * L < given * 1.005


def scene_with(over):
    """A test scene (helpers.scene)."""
    from helpers import scene

    return scene(over)


def test_no_melting_anywhere_below_the_melting_point():
    """Snow at -3 °C under air at -0.5 °C and a body at -0.2 °C: it warms, never melts (w = 0 exactly)."""
    sc = scene_with({**MELT, "snow": {"temperature": -3.0}, "heat": {"convection": 3000.0, "air_temperature": -0.5},
                     "bodies": [_ball(temperature=-0.2)]})
    sim = snowsim.Simulation(sc)
    sim.advance(0.3)
    st = sim.state
    snow = st.phase != OBJECT
    assert st.T[snow].max() > -2.9  # it did warm
    assert st.w.max() == 0.0 and st.refrozen.max() == 0.0
    assert not np.any(st.phase == WATER)


def test_load_melts_snow_at_its_pressure_melting_point():
    """A settling block at -0.05 °C with a stress concentration f_c = 10^4 (slope 7.4e-4 K/Pa): where
    beta f_c p > 0.05 K (p > 68 Pa: the loaded lower part) it melts and sits at T_m(p) = -beta f_c p,
    elsewhere it stays dry and below its melting point: the melting point is lower under load by the
    Clausius-Clapeyron slope."""
    slope = 7.4e-8 * 1e4
    sc = scene_with({**MELT, "snow": {"temperature": -0.05},
                     "melting": {"enabled": True, "contact_stress_factor": 1e4}})
    sim = snowsim.Simulation(sc)
    sim.advance(0.1)
    st = sim.state
    p = np.maximum(st.p.astype(np.float64), 0.0)
    assert np.allclose(st.t_melt, -slope * p, atol=1e-6)
    wet = st.w > 0
    assert wet.sum() > 0.1 * st.n and (~wet).sum() > 0.1 * st.n
    assert np.allclose(st.T[wet], st.t_melt[wet], atol=1e-6)  # melting ice is at its melting point
    assert np.all(st.T[~wet] <= st.t_melt[~wet] + 1e-6)
    assert np.median(p[wet]) > 0.05 / slope > np.median(p[~wet])
    assert st.x[wet, 2].mean() < st.x[~wet, 2].mean()  # the loaded bottom melts, the top does not


WATER_BOX = {**MELT, "snow": {"temperature": 0.0,
                              "viscosity": {"yield_stress": 0.0, "flow_index": 1.0, "consistency": 30.0}},
             "melting": {"enabled": True, "water_viscosity": 30.0}, "sintering": {"enabled": False},
             "domain": {"min": [0, 0, 0], "max": [0.08, 0.08, 0.2], "wall": {"friction": 0.0}}}


def _full_kernels(st, h):
    """Particles at least h from the walls of the 0.08 m box and from the top: full kernels."""
    x = st.x
    top = np.percentile(x[:, 2], 99.5)
    return np.all((x[:, :2] > h) & (x[:, :2] < 0.08 - h), axis=1) & (x[:, 2] > h) & (x[:, 2] < top - h)


def test_meltwater_has_its_own_rest_density_and_weight():
    """A water block (liquid_fraction 1) is packed at rho_w = 1000 kg/m^3 (the volume-fraction density
    phi = 1), settles within 2 % of it, and in its interior the pressure force carries rho_w g:
    -grad p / rho = -g with rho the water's density (with the snow's it would be 2.5 g)."""
    sc = scene_with({**WATER_BOX, "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.08, 0.08, 0.08],
                                               "liquid_fraction": 1.0, "temperature": 0.0}]})
    sim = snowsim.Simulation(sc)
    st = sim.state
    assert np.all(st.phase == WATER) and np.allclose(st.rho0, 1000.0)
    sim.evaluate(time_step=False)
    deep = _full_kernels(st, sim.model.sph.h)
    assert np.allclose(st.rho[deep], 1000.0, rtol=1e-4)  # the lattice is packed to the rest density
    sim.advance(0.3)
    deep = _full_kernels(st, sim.model.sph.h)
    assert deep.sum() > 20
    assert st.rho[deep].mean() == pytest.approx(1000.0, rel=0.02)
    a_z = []
    for _ in range(40):  # averaged over 40 steps (60 ms): the block still rocks at 0.3 s
        sim.step()
        a_z.append(sim.stage("implicit_pressure").solver.a_p[_full_kernels(st, sim.model.sph.h), 2].mean())
    # within 10 % (the still settling block's viscous stress carries the rest); a pressure force with
    # the snow's density would give 2.5 g
    assert np.mean(a_z) == pytest.approx(9.81, rel=0.1)


def test_snow_rests_on_meltwater_without_a_spurious_interface_compression():
    """Snow (400 kg/m^3, 4 cm) over water (1000): the volume-fraction density reads the layers on
    either side of the interface as the bulk (phi within 2 % of the water's), where a mass sum
    would read a snow particle with water neighbours 75 % compressed.  (The pressure across the
    interface is not yet continuous within 5 %: docs/physics.md#meltwater.)  Measured after 0.6 s:
    the hourglass control of the viscous operator damps the settling of the water's top layer
    (-2.8 / -1.5 / -0.7 / -0.3 % of the bulk at 0.2 / 0.4 / 0.6 / 0.8 s; without it -0.3 % at 0.2 s)."""
    sc = scene_with({**WATER_BOX, "regions": [
        {"shape": "box", "min": [0, 0, 0], "max": [0.08, 0.08, 0.08], "liquid_fraction": 1.0, "temperature": 0.0},
        {"shape": "box", "min": [0, 0, 0.08], "max": [0.08, 0.08, 0.12], "temperature": 0.0}]})
    sim = snowsim.Simulation(sc)
    st = sim.state
    sim.advance(0.6)
    z, water, snow = st.x[:, 2], st.phase == WATER, st.phase == SNOW
    inner = np.all((st.x[:, :2] > 0.02) & (st.x[:, :2] < 0.06), axis=1)
    top, bottom = z[water].max(), z[snow].min()
    assert bottom > top - 0.005  # the snow stays on top
    phi = st.rho_hat / 400.0
    below = inner & water & (z > top - 0.01)
    above = inner & snow & (z < bottom + 0.01)
    bulk = inner & water & (z < top - 0.02) & (z > 0.02)
    assert below.sum() > 5 and above.sum() > 5 and bulk.sum() > 20
    assert abs(phi[below].mean() - phi[bulk].mean()) < 0.02
    assert abs(phi[above].mean() - phi[bulk].mean()) < 0.02


def test_melt_scene_ball_melts_its_way_down():
    """The built-in ``melt``: the +150 °C ball sinks by melting, the same ball at 0 °C only settles
    (measured at 0.5 s: 1.87 cm against 0.70 cm; 3.14 cm against 0.95 cm at 2 s; with the paper's
    viscous operator, whose snowpack gives way more easily, 2.79 / 0.74 and 4.53 / 0.95 cm); the meltwater is
    water particles of their own density, and the heat the ball gave up went into melting: L x
    melted mass is more than 70 % of it and not more (within 0.5 %; the box is closed and
    insulated, the water's warming takes the rest)."""
    hot = snowsim.Simulation("melt")
    cfg = hot.scene.config
    cold_cfg = {**cfg, "bodies": [{**cfg["bodies"][0], "temperature": 0.0}]}
    cold = snowsim.Simulation(snowsim.Scene(snowsim.scene.validate(cold_cfg, "<melt-cold>"), "<melt-cold>"))
    e_ball0 = hot.state.h[hot.state.phase == OBJECT].astype(np.float64) * hot.state.m_th[hot.state.phase == OBJECT]
    z0 = float(hot.state.bodies.X[0][2])  # the same start for both
    for sim in (hot, cold):
        sim.advance(0.5)
    st = hot.state
    ball = st.phase == OBJECT
    given = e_ball0.sum() - float((st.h[ball] * st.m_th[ball].astype(np.float64)).sum())
    melted = float((st.m[~ball].astype(np.float64) * st.w[~ball]).sum())
    sink_hot, sink_cold = z0 - st.bodies.X[0][2], z0 - cold.state.bodies.X[0][2]
    assert sink_hot > 2.0 * sink_cold and sink_hot - sink_cold > 0.01
    assert (st.phase == WATER).sum() > 20
    assert st.rho[st.phase == WATER].mean() > 700.0  # water, not snow (400): pooled, partly at the surface
    assert melted * L <= given * 1.005 and melted * L > 0.7 * given


def test_a_melting_run_resumes_bit_identically(tmp_path):
    """melt for 0.3 s, then --resume to 0.6 s: the same bytes in every frame (enthalpy, liquid and
    refrozen fractions, rest densities and contact radii are carried in the checkpoint)."""
    import hashlib

    from snowsim.cli import main

    def digest(run):
        out = {}
        for f in sorted((run / "frames").glob("frame_*.npz")):
            with np.load(f) as z:
                out.update({f"{f.stem}/{k}": hashlib.sha256(z[k].tobytes()).hexdigest() for k in z.files})
        return out

    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", "melt", "--out", str(a), "--quiet", "--duration", "0.6", "--fps", "10"]) == 0
    assert main(["run", "melt", "--out", str(b), "--quiet", "--duration", "0.3", "--fps", "10"]) == 0
    assert main(["run", "melt", "--out", str(b), "--quiet", "--duration", "0.6", "--fps", "10", "--resume"]) == 0
    da, db = digest(a), digest(b)
    assert "frame_00006/w" in da and da == db


def test_a_refrozen_crust_deforms_less_under_the_same_stamp():
    """The same 225 g box dropped at 1 m/s on fresh snow and on a melt-freeze crust (refrozen
    fraction 0.5, so 1 + 3 x 0.5 = 2.5 times the yield stress and consistency): it sinks less into
    the crust (measured 2.1 cm against 4.5 cm).  The whole sequence, a footprint melted, refrozen
    and stamped again, is test_a_refrozen_footprint_deforms_less_under_the_same_second_stamp."""
    sink = {}
    for r in (0.0, 0.5):
        sc = scene_with({**MELT, "snow": {"temperature": -2.0}, "heat": {"convection": 0.0, "air_temperature": -2.0},
                         "domain": {"min": [0, 0, 0], "max": [0.12, 0.12, 0.2]},
                         "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.12, 0.12, 0.06],
                                      "refrozen_fraction": r}],
                         "bodies": [{"name": "stamp", "shape": "box", "size": [0.05, 0.05, 0.03],
                                     "position": [0.06, 0.06, 0.081], "density": 3000.0, "temperature": -2.0,
                                     "velocity": [0, 0, -1.0], "sintering": 0.0}]})
        sim = snowsim.Simulation(sc)
        z0 = sim.state.bodies.X[0][2]
        sim.advance(0.3)
        sink[r] = z0 - sim.state.bodies.X[0][2]
        assert sim.state.w.max() == 0.0  # nothing melts at -2 °C
    assert sink[0.0] > 0.02 and sink[0.5] < 0.7 * sink[0.0], sink


def _restamp(first: str, t_refreeze: float = 1.6, settle: float = 0.5, density: float = 6500.0):
    """Sink [m] in ``settle`` s of the same stamp (5 x 5 x 3 cm, ``density`` 6,500 kg/m^3: 1.9 kPa
    on its base) set down at rest on 10 cm of 0 °C snow.  ``first``: 'warm' the surface is a footprint
    an iron at +30 °C pressed 1.5 cm deep and held for 0.45 s (it melts a wet layer), 'cold' the
    same footprint pressed with the iron at 0 °C (no melt), 'fresh' no first stamp.  From 0.45 s
    the air is at -30 °C (strong convection, snow conductivity 1e-3 m^2/s), so the wet layer
    refreezes by ``t_refreeze``.  Then the stamp, parked high above, is put at rest 7 mm above
    the highest snow under it and released (a ``release`` script phase).  The viscosity solve runs to
    a tolerance of 1e-4: the sinks are a millimetre or less, and the default 1e-3 lets the snow under
    the load creep by about half of that in 0.5 s (the truncated solve's error, in the smooth modes
    that CG reduces slowest).  Returns (sink, state)."""
    t_lift, depth = 0.45, 0.1
    iron = [{"start": 0.0, "velocity": [0, 0, -0.1]}, {"start": 0.15}, {"start": t_lift, "velocity": [0, 0, 0.4]},
            {"start": t_lift + 0.3}] if first != "fresh" else [{"start": 0.0}]
    sc = scene_with({"melting": {"enabled": True},
                     "simulation": {"pressure_solver": "implicit", "contact_solver": "implicit", "dt_max": 0.005},
                     "snow": {"temperature": 0.0, "conductivity": 1e-3, "viscosity": {"tolerance": 1e-4}},
                     "heat": {"convection": 3e4, "air_temperature_curve": [[t_lift, 0.0], [t_lift + 0.05, -30.0]]},
                     "domain": {"min": [0, 0, 0], "max": [0.12, 0.12, 0.3]},
                     "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.12, 0.12, depth]}],
                     "bodies": [{"name": "iron", "shape": "box", "size": [0.05, 0.05, 0.03],
                                 "position": [0.06, 0.06, depth + 0.0155 if first != "fresh" else 0.2],
                                 "density": 3000.0, "heat_capacity": 1000.0,
                                 "temperature": 30.0 if first == "warm" else 0.0, "sintering": 0.0,
                                 "motion": "scripted", "script": iron},
                                {"name": "stamp", "shape": "box", "size": [0.05, 0.05, 0.03],
                                 "position": [0.06, 0.06, 0.27], "density": density, "temperature": 0.0,
                                 "conductivity": 0.0, "sintering": 0.0, "motion": "scripted",
                                 "script": [{"start": 0.0}, {"start": t_refreeze, "release": True}]}]})
    sim = snowsim.Simulation(sc)
    st = sim.state
    sim.advance(t_refreeze)
    under = (st.body < 0) & np.all(np.abs(st.x[:, :2] - 0.06) < 0.02, axis=1)
    stamp = st.body == 1
    b = st.bodies
    b.X[1, 2] += st.x[under, 2].max() + 0.007 - st.x[stamp, 2].min()
    b.V[1], b.L[1] = 0.0, 0.0
    b.set_particles(st.body, st.r_local, st.x, st.v)
    z0 = st.x[stamp, 2].min()
    sim.advance(settle)  # (the particles are re-sorted every step: masks are taken anew)
    return z0 - st.x[st.body == 1, 2].min(), st


@pytest.mark.slow  # 80-130 s (three 2.1 s runs at tolerance 1e-4); in CI its crust half is the test above
def test_a_refrozen_footprint_deforms_less_under_the_same_second_stamp():
    """The sequence stamp, refreeze, second stamp.  The stamp's 1.9 kPa, about 6 tau_0, is near the
    bearing capacity of fresh snow (Prandtl-Skempton: about 6 tau_0 under a square footing): it
    sinks into fresh snow until the snow under it is compacted; a footprint, compacted already,
    bears it better; a footprint that melted and refroze (refrozen fraction r up to 0.6 in its floor
    and walls, 1 + 3 r times the yield stress) better still.  Measured after 0.5 s: 1.14 mm fresh,
    0.33 mm dry footprint, 0.09 mm refrozen footprint (viscosity tolerance 1e-4; at 1e-5 1.11, 0.35,
    0.18 mm; at the default 1e-3 1.29, 0.99, 0.75 mm, the order kept but within the solve's creep)."""
    sink = {}
    for first in ("warm", "cold", "fresh"):
        sink[first], st = _restamp(first)
        snow = st.body < 0
        if first == "warm":
            assert st.refrozen[snow].max() > 0.3 and (st.refrozen[snow] > 0.05).sum() >= 25  # the footprint refroze
            assert st.w[snow].max() < 0.05  # and is (nearly) dry again
        else:  # only what the load's pressure melting (a few 1e-4 K) melted and refroze
            assert st.refrozen[snow].max() < 0.01
    assert sink["warm"] < 0.7 * sink["cold"] and sink["cold"] < 0.7 * sink["fresh"], sink


@pytest.mark.parametrize("over, field, words", [
    ({"melting": {"enabled": True}, "snow": {"pressure_force": "symmetric"}}, "snow.pressure_force",
     "not yet available"),
    ({"regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.1, 0.1, 0.1], "liquid_fraction": 0.5}]},
     "regions[0].liquid_fraction", "needs melting.enabled"),
    ({"melting": {"enabled": True}, "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.1, 0.1, 0.1],
                                                 "temperature": 2.0}]}, "regions[0].temperature", "water"),
    ({"melting": {"enabled": True}, "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.1, 0.1, 0.1],
                                                 "temperature": 0.0, "liquid_fraction": 0.4,
                                                 "refrozen_fraction": 0.7}]}, "regions[0].refrozen_fraction",
     "1 - liquid_fraction"),
    ({"melting": {"enabled": True}, "heat": {"enabled": False}}, "melting.enabled", "heat.enabled"),
])
def test_melting_scene_errors_name_the_field(over, field, words):
    from helpers import BASE, deep_merge

    from snowsim.scene import SceneError, validate

    with pytest.raises(SceneError) as e:
        validate(deep_merge(BASE, over), "scene.toml")
    assert e.value.field == field and words in e.value.message and "scene.toml" in str(e.value)


def _settled_water(regions, settle=1.0, samples=25, smoothing_ratio=2.0):
    """A 0.12 m wide walled column (frictionless walls, Newtonian snow and water of 30 and 75 Pa s,
    no sintering, implicit), settled for ``settle`` s, then sampled every 20 ms."""
    sc = scene_with({"simulation": {"pressure_solver": "implicit", "contact_solver": "implicit"},
                     "domain": {"min": [0, 0, 0], "max": [0.12, 0.12, 0.4], "wall": {"friction": 0.0}},
                     "sintering": {"enabled": False}, "heat": {"convection": 0.0},
                     "melting": {"enabled": True, "water_viscosity": 75.0},
                     "snow": {"temperature": 0.0, "smoothing_ratio": smoothing_ratio,
                              "viscosity": {"yield_stress": 0.0, "flow_index": 1.0, "consistency": 30.0}},
                     "regions": regions})
    sim = snowsim.Simulation(sc)
    sim.advance(settle)
    for _ in range(samples):
        sim.advance(0.02)
        yield sim


@pytest.mark.slow
def test_settled_water_column_is_hydrostatic_at_its_own_density():
    """dp/dz = -rho_w g in a settled water column 0.25 m high (8,704 particles; reference as in
    test_settling): the slope within 10 % of rho_w g, and within 10 % after the gradient moment M
    of the packing (measured 1.038 and M = 1.002).  With Müller's spiky force it was 0.74."""
    from helpers import gradient_moment, interior

    slopes = []
    # at +1 °C: water at 0 °C refreezes a little where conduction takes heat from it (the deeper water's
    # melting point is lower, and it is colder)
    for sim in _settled_water([{"shape": "box", "min": [0, 0, 0], "max": [0.12, 0.12, 0.25],
                                "liquid_fraction": 1.0, "temperature": 1.0}]):
        st = sim.state
        sel = interior(st, sim.model.sph.h, np.percentile(st.x[:, 2], 99.5))
        slopes.append(np.polyfit(st.x[sel, 2], st.p[sel], 1)[0])
    moment = gradient_moment(st, sim.model.sph, sel)
    assert np.all(st.phase == WATER) and st.rho[sel].mean() == pytest.approx(1000.0, rel=0.02)
    assert -np.mean(slopes) == pytest.approx(1000.0 * 9.81, rel=0.1)
    assert -np.mean(slopes) * moment == pytest.approx(1000.0 * 9.81, rel=0.1)


SNOW_OVER_WATER = [
    {"shape": "box", "min": [0, 0, 0], "max": [0.12, 0.12, 0.12], "liquid_fraction": 1.0, "temperature": 0.0},
    {"shape": "box", "min": [0, 0, 0.12], "max": [0.12, 0.12, 0.24], "temperature": 0.0}]


def _interface_pressures(sim):
    """(water's, snow's) pressure at the interface over the snow's weight per area: each phase's
    layer within 1.5 cm of the interface (mid-way between the water's 99th and the snow's 1st
    height percentile, inner 6 x 6 cm), brought to it with its own rho g."""
    st = sim.state
    z, water, snow = st.x[:, 2], st.phase == WATER, st.phase == SNOW
    inner = np.all((st.x[:, :2] > 0.03) & (st.x[:, :2] < 0.09), axis=1)
    zi = 0.5 * (np.percentile(z[water], 99) + np.percentile(z[snow], 1))
    below = inner & water & (z > zi - 0.015)
    above = inner & snow & (z < zi + 0.015)
    weight = st.m[snow].astype(np.float64).sum() * 9.81 / 0.12**2
    p_w = st.p[below].mean() - 1000.0 * 9.81 * (zi - z[below].mean())
    p_s = st.p[above].mean() + st.rho[above].mean() * 9.81 * (z[above].mean() - zi)
    return p_w / weight, p_s / weight


@pytest.mark.slow
def test_water_under_snow_carries_the_snow_at_the_interface():
    """Snow 0.12 m over water 0.12 m, settled: the water's pressure at the interface is the snow's
    weight per area within 5 % (measured -0.4 %): no spurious jump on the water's side.  (The
    snow's layer just above reads 16 % more at the default h = 2 spacings: the snow stands 12 %
    steep, its kernel gradient's moment on the snow packing being 0.95; see the next test and
    docs/physics.md#meltwater.)"""
    pw = np.mean([_interface_pressures(sim)[0] for sim in _settled_water(SNOW_OVER_WATER)])
    assert pw == pytest.approx(1.0, rel=0.05)


@pytest.mark.slow
def test_snow_and_water_pressures_meet_at_the_interface_as_the_kernel_widens():
    """The same column at h = 2 and 3 spacings (snow.smoothing_ratio), 10 samples each.  The water's
    side is the snow's weight within 5 % at both; the jump between the sides falls as the kernel
    widens and at h = 3 the pressure is continuous within 5 % of the weight.  Measured (water's
    side, snow's side): h = 2: 0.992, 1.132 (jump 0.139); h = 2.5: 1.008, 1.052 (0.044); h = 3:
    0.964, 0.982 (0.018).  The jump is the snow's own gradient error (Wendland's C2 has moment
    0.95 on the snow lattice at 2 spacings, 0.97 at 2.5), not a spurious interface force."""
    jump = {}
    for ratio in (2.0, 3.0):
        sides = np.array([_interface_pressures(sim) for sim in _settled_water(SNOW_OVER_WATER, samples=10,
                                                                              smoothing_ratio=ratio)])
        p_w, p_s = sides.mean(axis=0)
        assert p_w == pytest.approx(1.0, rel=0.05), (ratio, p_w, p_s)
        jump[ratio] = abs(p_s - p_w)
    assert jump[3.0] < 0.05 and jump[3.0] < 0.5 * jump[2.0], jump

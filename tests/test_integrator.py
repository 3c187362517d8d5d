"""Time-step reductions and blow-up detection."""

import numpy as np
import pytest

import snowsim
from snowsim.physics import integrator_symplectic_euler as integ


def test_parallel_reductions_match_numpy():
    rng = np.random.default_rng(0)
    for _ in range(5):
        v = rng.normal(size=(50_000, 3)).astype(np.float32)
        a = rng.normal(size=(50_000, 3)).astype(np.float32)
        vm, am = integ.max_speed_and_acceleration(v, a)
        assert vm == pytest.approx(np.linalg.norm(v, axis=1).max(), rel=1e-6)
        assert am == pytest.approx(np.linalg.norm(a, axis=1).max(), rel=1e-6)
        rho, eta = rng.uniform(1, 2, 50_000), rng.uniform(0, 1, 50_000)
        assert integ.min_ratio(rho, eta) == pytest.approx((rho / eta).min(), rel=1e-12)


def test_non_finite_velocity_stops_the_run(make_scene):
    sim = snowsim.Simulation(make_scene())
    sim.step()
    sim.state.v[7, 2] = np.nan
    with pytest.raises(snowsim.SimulationError, match="non-finite"):
        sim.step()


def test_free_fall_matches_closed_form(make_scene):
    """A lone particle, no walls: z(t) = z0 - g t^2 / 2; symplectic Euler errs by g t dt / 2."""
    sc = make_scene({"simulation": {"dt_max": 1e-3, "precision": "float64"}, "domain": {"walls": []},
                     "regions": [{"shape": "box", "min": [0.1, 0.1, 0.15], "max": [0.11, 0.11, 0.16]}]})
    sim = snowsim.Simulation(sc)
    z0 = sim.state.x[0, 2]
    sim.advance(0.1)
    t = sim.state.time
    exact = z0 - 0.5 * 9.81 * t * t
    assert sim.state.x[0, 2] == pytest.approx(exact, abs=0.5 * 9.81 * t * sim.stats.dt_max * 1.01)
    assert sim.state.v[0, 2] == pytest.approx(-9.81 * t, rel=1e-9)


def test_steps_to_a_frame_time_are_equal_and_within_the_limit(make_scene):
    """Stepping to a frame time t_f takes k = ceil((t_f - t) / dt_limit) equal steps of (t_f - t) / k,
    none above the limit, instead of full steps and a short remainder (an abrupt change of dt that sets
    the implicit solves back).  A lone falling particle with dt_max = 0.2 ms below its CFL limit
    (0.4 h / c = 0.4 ms): the limit is dt_max throughout."""
    sc = make_scene({"simulation": {"dt_max": 2e-4, "precision": "float64"}, "domain": {"walls": []},
                     "regions": [{"shape": "box", "min": [0.1, 0.1, 0.15], "max": [0.11, 0.11, 0.16]}]})
    sim = snowsim.Simulation(sc)
    frame = 1.0 / 60.0  # 83.3 steps of the limit: 84 steps of 0.1984 ms, not 83 of 0.2 ms and one of 0.067 ms
    dts = []
    while sim.state.time < frame - 1e-15:
        dts.append(sim.step(frame))
    assert len(dts) == 84
    assert max(dts) <= 2e-4 * (1.0 + 1e-6)
    assert max(dts) - min(dts) < 1e-15
    assert sim.state.time == pytest.approx(frame, abs=1e-15)
    assert sim.stats.limiter_counts == {"dt_max": 83, "frame": 1}


def test_a_step_limit_not_after_now_is_refused_and_leaves_the_state(make_scene):
    """step(t_limit) with t_limit at or before the current time would take a step of dt <= 0 (a
    negative step ran a resting box out of the domain at 1e21 m/s): it is refused before any stage
    runs, the state untouched."""
    sim = snowsim.Simulation(make_scene())
    sim.step()
    t, x = sim.state.time, sim.state.x.copy()
    for bad in (t, t - 1e-3, float("nan")):
        with pytest.raises(ValueError, match="after the current time"):
            sim.step(bad)
    assert sim.state.time == t
    assert np.array_equal(sim.state.x, x)
    assert sim.step(t + 1e-4) == pytest.approx(1e-4)


def test_a_step_grows_by_at_most_max_step_growth(make_scene):
    """simulation.max_step_growth = 1.5: after a 10 us step (to a near t_limit) each step is at most 1.5x the
    one before, dt_k = 1e-5 * 1.5^k, until dt_max (0.2 ms) binds; without it the next step is dt_max."""
    over = {"simulation": {"dt_max": 2e-4, "precision": "float64"}, "domain": {"walls": []},
            "regions": [{"shape": "box", "min": [0.1, 0.1, 0.15], "max": [0.11, 0.11, 0.16]}]}
    for growth in (1.5, 0.0):
        sim = snowsim.Simulation(make_scene(dict(over, simulation=dict(over["simulation"], max_step_growth=growth))))
        sim.step()
        t = sim.state.time
        assert sim.step(t + 1e-5) == pytest.approx(1e-5, rel=1e-12)
        dts = [sim.step() for _ in range(9)]
        if growth == 0.0:
            assert dts[0] == pytest.approx(2e-4)
            continue
        expected = [min(1e-5 * 1.5 ** (k + 1), 2e-4) for k in range(9)]
        assert dts == pytest.approx(expected, rel=1e-9)
        assert sim.stats.limiter_counts["growth"] == 7  # 1.5e-5 ... 1.71e-4; the 8th would pass dt_max


def test_evaluate_leaves_the_growth_limit_of_the_next_step_alone(make_scene):
    """Simulation.evaluate runs the stages to the time step without advancing: the step after it is the one
    a plain step takes, also while max_step_growth binds (the limit reads the last step taken)."""
    over = {"simulation": {"dt_max": 2e-4, "precision": "float64", "max_step_growth": 1.5}, "domain": {"walls": []},
            "regions": [{"shape": "box", "min": [0.1, 0.1, 0.15], "max": [0.11, 0.11, 0.16]}]}
    a, b = snowsim.Simulation(make_scene(over)), snowsim.Simulation(make_scene(over))
    for sim in (a, b):
        sim.step()
        sim.step(sim.state.time + 1e-5)
    plain = [a.step() for _ in range(3)]  # 1.5e-5, 2.25e-5, 3.375e-5: the growth limit binds
    evaluated = []
    for _ in range(3):
        b.evaluate()
        evaluated.append(b.step())
    assert evaluated == plain
    assert plain == pytest.approx([1.5e-5, 2.25e-5, 3.375e-5], rel=1e-9)

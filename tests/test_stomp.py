"""The paper's shoe-stamp scene (§3.2) end to end: `snowsim run stomp` and `snowsim render`.

One run of the built-in scene (the whole 2 s, through the CLI) is shared by the tests of this module.
"""

import json

import numpy as np
import pytest

from snowsim import load_scene
from snowsim.cli import main
from snowsim.render import read_metrics

LIFT_END = 0.85  # the scene's lift phase ends here (bodies.script[4].start)


@pytest.fixture(scope="module")
def stomp_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("stomp") / "run"
    assert main(["run", "stomp", "--out", str(out), "--quiet"]) == 0
    return out


def test_scene_phases_match_the_test_constants():
    script = load_scene("stomp").config["bodies"][0]["script"]
    assert script[4]["start"] == LIFT_END and script[3]["velocity"][2] > 0  # phase 3 lifts, phase 4 holds


def test_runs_end_to_end_without_nan(stomp_run):
    summary = json.loads((stomp_run / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["simulated_time_s"] == pytest.approx(2.0)
    frames = sorted((stomp_run / "frames").glob("frame_*.npz"))
    assert len(frames) == 121  # 2 s at 60 fps
    for f in frames[::6] + frames[-1:]:
        d = np.load(f)
        for key in ("x", "v", "rho", "p", "T"):
            assert np.isfinite(d[key]).all(), (f.name, key)


def test_no_snow_particle_is_created_lost_or_leaves_the_box(stomp_run):
    """The same snow particles (count and phase) in every frame, all inside the walled box."""
    frames = sorted((stomp_run / "frames").glob("frame_*.npz"))
    snow0 = np.load(frames[0])["material"] == 0
    lo = np.asarray(load_scene("stomp").config["domain"]["min"])
    hi = np.asarray(load_scene("stomp").config["domain"]["max"])
    for f in frames[::10] + frames[-1:]:
        d = np.load(f)
        assert np.array_equal(d["material"] == 0, snow0) and np.array_equal(d["body"] < 0, snow0)
        assert np.all(d["x"] >= lo - 1e-6) and np.all(d["x"][:, :2] <= hi[:2] + 1e-6)
    summary = json.loads((stomp_run / "summary.json").read_text())
    assert summary["particles"]["snow"] == int(snow0.sum())


def test_attached_snow_is_what_an_independent_bond_graph_finds(stomp_run):
    """The attached count of metrics.csv, recomputed from the frame without ``metrics``: scipy's
    connected components of the graph of the module doc of ``snowsim.metrics`` (snow-snow pairs
    closer than d = (1 + sintering.reach) s, snow-shoe pairs closer than d moving with the shoe
    within metrics.velocity_tolerance, snow within s of a wall on the ground node): the snow in
    the shoe's component but not the ground's.  At 1.0 s, the shoe held up with snow on its sole."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    cfg = load_scene("stomp").config
    s = cfg["snow"]["spacing"]
    d_bond = (1.0 + cfg["sintering"]["reach"]) * s
    u_tol = cfg["metrics"]["velocity_tolerance"]
    m = read_metrics(stomp_run / "metrics.csv")
    k = int(np.argmin(np.abs(m["time"] - 1.0)))
    f = np.load(stomp_run / "frames" / f"frame_{k:05d}.npz")
    x, v, body = f["x"].astype(np.float64), f["v"].astype(np.float64), f["body"]
    n = len(x)
    shoe, ground = n, n + 1  # all shoe particles are one node, as is the ground
    pairs = cKDTree(x).query_pairs(d_bond, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    snow_i, snow_j = body[i] < 0, body[j] < 0
    together = np.linalg.norm(v[i] - v[j], axis=1) < u_tol
    keep = (snow_i & snow_j) | ((snow_i != snow_j) & together)
    a = np.where(body[i[keep]] >= 0, shoe, i[keep])
    b = np.where(body[j[keep]] >= 0, shoe, j[keep])
    lo, hi = np.asarray(cfg["domain"]["min"]), np.asarray(cfg["domain"]["max"])
    gap = np.stack([x[:, 0] - lo[0], hi[0] - x[:, 0], x[:, 1] - lo[1], hi[1] - x[:, 1], x[:, 2] - lo[2]], 1)
    grounded = np.flatnonzero((body < 0) & (gap.min(1) < s))  # walls x-, x+, y-, y+, z-
    a = np.concatenate([a, grounded])
    b = np.concatenate([b, np.full(len(grounded), ground)])
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n + 2, n + 2))
    _, label = connected_components(graph, directed=False)
    attached = (body < 0) & (label[:n] == label[shoe]) & (label[shoe] != label[ground])
    assert attached.sum() >= 10  # the test means something: snow is stuck to the lifted sole
    assert attached.sum() == m["attached_count[shoe]"][k]
    assert attached.sum() + m["scattered_count"][k] < (body < 0).sum()


def test_snow_sticks_to_the_sole_and_breaks_off(stomp_run):
    """After the lift the shoe carries snow (sintering); the knock at 1.15 s throws some of it off."""
    m = read_metrics(stomp_run / "metrics.csv")
    t, att, scat = m["time"], m["attached_count[shoe]"], m["scattered_count"]
    lifted = (t > LIFT_END) & (t < 1.15)
    assert att[lifted].min() >= 10  # at least ten particles stay on the sole while it is held up
    assert att[t < 0.4].max() == 0  # while the shoe stands in the snow it carries nothing
    assert scat[t > 1.15].max() >= 5  # pieces break off and fly (airborne 1.16-1.20 s: frames at 60 fps catch it)
    assert att[-1] < att[lifted].max()  # the knock removed some of the stuck snow


def test_footprint_stays(stomp_run):
    """Depth 1 s after the lift is at least 70 % of its maximum (snow is a yield-stress material)."""
    m = read_metrics(stomp_run / "metrics.csv")
    t, depth = m["time"], m["footprint_depth"]
    later = depth[np.argmin(np.abs(t - (LIFT_END + 1.0)))]
    assert depth.max() > 0.02  # the shoe pressed in by more than two particle layers
    assert later >= 0.7 * depth.max()
    assert m["footprint_volume"][-1] > 0


def test_warm_shoe_warms_the_snow(stomp_run):
    """The 5 °C shoe heats the -1 °C snow it touches (conduction, eq. 9); the air is at the snow's temperature."""
    m = read_metrics(stomp_run / "metrics.csv")
    assert m["T_snow_max"][0] == pytest.approx(-1.0, abs=1e-6)
    assert m["T_snow_max"].max() > 0.0
    assert m["T_snow_min"].min() >= -1.0 - 1e-6  # nothing colder than the coldest start or the air


def test_render_frames_and_metrics_plot(stomp_run, capsys):
    assert main(["render", str(stomp_run), "--every", "40", "--no-video", "--quiet", "--engine", "matplotlib"]) == 0
    out = capsys.readouterr().out
    assert "metrics.png" in out
    assert (stomp_run / "render" / "metrics.png").stat().st_size > 10_000
    assert len(list((stomp_run / "render").glob("frame_*.png"))) == 4
    summary = json.loads((stomp_run / "summary.json").read_text())
    adh = summary["adhesion"]
    assert adh["final"]["frame"] == 120 and adh["max_attached_mass"]["shoe"]["value"] > 0


@pytest.fixture(scope="module")
def wet_stomp_run(tmp_path_factory):
    """The built-in ``wet-stomp`` up to 1.1 s: lifted and held, before the knock."""
    out = tmp_path_factory.mktemp("wet-stomp") / "run"
    assert main(["run", "wet-stomp", "--out", str(out), "--quiet", "--duration", "1.1"]) == 0
    return out


def test_wet_stomp_carries_more_snow_on_the_sole_than_stomp(stomp_run, wet_stomp_run):
    """At 0 °C under a +30 °C sole a film melts (melting.enabled): capillary bonds (up to 3x the dry
    sintering, docs/physics.md#wet-snow) hold more snow on the lifted sole than in ``stomp`` (-1 °C,
    dry), over the whole time it is held up (0.85-1.1 s).  Measured: 20.6 g at most in
    stomp, 32.1 g at least in wet-stomp (1.56x)."""
    dry, wet = read_metrics(stomp_run / "metrics.csv"), read_metrics(wet_stomp_run / "metrics.csv")
    held = lambda m: (m["time"] > LIFT_END) & (m["time"] < 1.1)  # noqa: E731
    assert wet["attached_mass[shoe]"][held(wet)].min() > 1.3 * dry["attached_mass[shoe]"][held(dry)].max()
    assert wet["melted_mass"][-1] > 0.0 and "melted_mass" not in dry
    summary = json.loads((wet_stomp_run / "summary.json").read_text())
    assert summary["melting"]["melted_mass_kg"] == pytest.approx(wet["melted_mass"][-1], rel=1e-6)

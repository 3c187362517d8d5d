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


def test_snow_mass_and_count_conserved(stomp_run):
    """No particle is created or lost: the same count of snow particles of the same mass in every frame,
    and snow mass = grounded + attached + scattered in every metrics row."""
    frames = sorted((stomp_run / "frames").glob("frame_*.npz"))
    first = np.load(frames[0])
    snow0 = first["body"] < 0
    lo = np.asarray(load_scene("stomp").config["domain"]["min"])
    hi = np.asarray(load_scene("stomp").config["domain"]["max"])
    for f in frames[::10] + frames[-1:]:
        d = np.load(f)
        assert np.array_equal(d["body"] < 0, snow0)
        assert np.all(d["x"] >= lo - 1e-6) and np.all(d["x"][:, :2] <= hi[:2] + 1e-6)
    m = read_metrics(stomp_run / "metrics.csv")
    summary = json.loads((stomp_run / "summary.json").read_text())
    count = summary["particles"]["snow"]
    assert count == int(snow0.sum())
    parts = m["grounded_mass"] + m["scattered_mass"] + m["attached_mass[shoe]"]
    assert np.allclose(parts, parts[0], rtol=1e-6)
    assert np.all(m["scattered_count"] + m["attached_count[shoe]"] <= count)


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
    assert main(["render", str(stomp_run), "--every", "40", "--no-video", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "metrics.png" in out
    assert (stomp_run / "render" / "metrics.png").stat().st_size > 10_000
    assert len(list((stomp_run / "render").glob("frame_*.png"))) == 4
    summary = json.loads((stomp_run / "summary.json").read_text())
    adh = summary["adhesion"]
    assert adh["final"]["frame"] == 120 and adh["max_attached_mass"]["shoe"]["value"] > 0

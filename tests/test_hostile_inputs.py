"""Hostile input: every case gets one clean line naming the file and the field, and exit code 2,
before anything is written or any large array is allocated; a run that goes wrong stops with
exit code 3 and a reason.  Never a traceback, never a hang.

The corpus: the hand-written cases below (those found by trying the tool as a new user would)
and a hypothesis generator of hostile scenes (bodies, regions, absurd sizes and spacings; 400
examples) on top of ``test_scene_errors``' 150 single-key mutations.
"""

import contextlib
import copy
import io
import json
import subprocess
import sys
import time

import numpy as np
import pytest
import tomli_w
from helpers import BASE, deep_merge
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import snowsim
from snowsim import SceneError, load_scene
from snowsim.cli import main

BOX = {"name": "b", "shape": "box", "size": [0.04, 0.04, 0.04], "position": [0.1, 0.1, 0.16]}


def _cli(argv):
    """main(argv) in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _write(tmp_path, over=None, text=None, name="scene.toml"):
    p = tmp_path / name
    if text is not None:
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
    else:
        p.write_text(tomli_w.dumps(deep_merge(BASE, over or {})))
    return p


def _stl(tmp_path):
    p = tmp_path / "broken.stl"
    p.write_bytes(bytes(80) + (1000).to_bytes(4, "little") + bytes(500))  # declares 1000 triangles, holds 10
    return {"bodies": [{"shape": "mesh", "mesh": str(p), "position": [0.1, 0.1, 0.16]}]}


# (id, scene overrides or a callable making them, field named, words in the message)
REFUSED = [
    ("step-growth-below-1", {"simulation": {"max_step_growth": 0.5}}, "simulation.max_step_growth",
     ["at least 1", "0.5"]),
    ("sphere-radius-100", {"bodies": [{"shape": "sphere", "radius": 100.0, "position": [0.1, 0.1, 0.16]}]},
     "bodies[0]", ["8e+12 lattice points"]),
    ("box-10-km", {"bodies": [dict(BOX, size=[1e4, 1e4, 1e4])]}, "bodies[0]", ["lattice points"]),
    ("mesh-scale-1e6", {"bodies": [{"shape": "mesh", "mesh": "snowsim:shoe.obj", "scale": [1e6] * 3,
                                    "position": [0.1, 0.1, 0.16]}]}, "bodies[0]", ["check its units"]),
    ("heightfield-wavelength-1e-6",
     {"regions": [{"shape": "heightfield", "min": [0.05, 0.05, 0.0], "max": [0.15, 0.15, 0.1],
                   "wavelength": 1e-6}]}, "regions[0].wavelength", ["at least snow.spacing"]),
    ("45M-particles", {"domain": {"max": [1.1, 1.1, 1.1]}, "snow": {"spacing": 0.003},
                       "regions": [{"shape": "box", "min": [0, 0, 0], "max": [1.05, 1.05, 1.05]}]},
     "snow.spacing", ["4.288e+07 particles", "GB of memory", "this machine has 8.0 GB"]),
    ("51M-particles", {"domain": {"max": [0.4, 0.4, 0.4]}, "snow": {"spacing": 0.001},
                       "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.4, 0.4, 0.32]}]},
     "regions[0]", ["5.12e+07 particles", "at most 5e+07"]),
    ("sphere-1m-in-0.2m-domain", {"bodies": [{"shape": "sphere", "radius": 1.0, "position": [0.1, 0.1, 0.16]}]},
     "bodies[0].position", ["reaches outside the domain"]),
    ("two-bodies-same-place", {"bodies": [dict(BOX, name="a"), dict(BOX, name="b")]},
     "bodies[1].position", ["overlaps bodies[0]", "64 of its 64"]),
    ("body-inside-snowpack", {"bodies": [dict(BOX, position=[0.1, 0.1, 0.05])]},
     "bodies[0].position", ["overlaps the snow"]),
    ("body-half-buried-offset-lattice", {"bodies": [dict(BOX, position=[0.105, 0.105, 0.105])]},
     "bodies[0].position", ["overlaps the snow"]),
    ("body-through-wall", {"bodies": [dict(BOX, position=[0.005, 0.1, 0.16])]},
     "bodies[0].position", ["reaches outside the domain"]),
    ("duplicate-body-names", {"bodies": [dict(BOX, name="a"), dict(BOX, name="a", position=[0.1, 0.1, 0.12 + 0.06])]},
     "bodies[1].name", ["already the name of bodies[0]"]),
    ("fps-1e-9", {"simulation": {"fps": 1e-9}}, "simulation.fps", ["[0.001, 100000]"]),
    ("ten-million-frames", {"simulation": {"fps": 1e5, "duration": 1e3}}, "simulation.fps", ["1e+08 frames"]),
    ("corrupt-binary-stl", _stl, "bodies[0].mesh", ["declares 1000 triangles", "not ASCII STL text"]),
    ("package-path-escape", {"bodies": [{"shape": "mesh", "mesh": "snowsim:../scene.py",
                                         "position": [0.1, 0.1, 0.16]}]},
     "bodies[0].mesh", ["not a file shipped with snowsim", "shoe.obj"]),
    ("package-path-subfolder", {"bodies": [{"shape": "mesh", "mesh": "snowsim:scenes/stomp.toml",
                                            "position": [0.1, 0.1, 0.16]}]},
     "bodies[0].mesh", ["not a file shipped with snowsim"]),
]


@pytest.mark.parametrize("over,field,words", [c[1:] for c in REFUSED], ids=[c[0] for c in REFUSED])
def test_refused_before_allocating(tmp_path, monkeypatch, over, field, words):
    """Refused by `validate` and by `run` (exit 2, one line, nothing written), in well under a second
    of validation: the counts and the memory are estimated in floating point before sampling."""
    monkeypatch.setattr(snowsim.scene, "physical_memory", lambda: 8e9)  # the same verdict on any machine
    over = over(tmp_path) if callable(over) else over
    p = _write(tmp_path, over)
    t0 = time.perf_counter()
    code, _, err = _cli(["validate", str(p)])
    assert time.perf_counter() - t0 < 10.0  # a hang guard, not a timing: estimates allocate nothing large
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(p) in err and f": {field}:" in err, err
    for w in words:
        assert w in err, err
    out = tmp_path / "out"
    code, _, err = _cli(["run", str(p), "--out", str(out), "--quiet"])
    assert code == 2 and f": {field}:" in err
    assert not out.exists()


def test_placed_bodies_that_touch_are_accepted(tmp_path):
    """A body one spacing above the snow surface, or against another body, or at the wall, is valid."""
    top = 0.1 - 0.005  # highest snow layer of BASE
    a = dict(BOX, name="a", position=[0.1, 0.1, top + 0.01 + 0.015])  # lowest body layer one spacing above
    b = dict(BOX, name="b", position=[0.1, 0.1, top + 0.01 + 0.015 + 0.04])  # stacked, one spacing apart
    c = dict(BOX, name="c", position=[0.015, 0.02, 0.16])  # its particles on the x- wall plane
    code, out, err = _cli(["validate", str(_write(tmp_path, {"bodies": [a, b, c]}))])
    assert code == 0, err
    assert "ok (1192 particles" in out  # 1000 snow + 3 x 64 body particles


def test_deeply_nested_toml(tmp_path):
    for text in ("x = " + "[" * 5000 + "]" * 5000 + "\n", "x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n"):
        p = _write(tmp_path, text=text)
        code, _, err = _cli(["validate", str(p)])
        assert code == 2 and "nested too deeply" in err and str(p) in err and err.count("\n") == 1


def test_utf8_byte_order_mark_is_read(tmp_path):
    p = _write(tmp_path, text=b"\xef\xbb\xbf" + tomli_w.dumps(BASE).encode())
    code, out, err = _cli(["validate", str(p)])
    assert code == 0, err
    assert "ok (1000 particles" in out


def test_body_leaving_the_domain_stops_the_run(tmp_path):
    """A body at -10,000 m/s beside the snow tunnels through the floor within its first steps: the
    run stops (exit 3) naming the body and the face, and keeps frame 0 and summary.json."""
    over = {"regions": [{"shape": "box", "min": [0.1, 0.05, 0.0], "max": [0.15, 0.15, 0.05]}],
            "bodies": [dict(BOX, position=[0.04, 0.1, 0.15], velocity=[0.0, 0.0, -1e4])]}
    out = tmp_path / "out"
    code, _, err = _cli(["run", str(_write(tmp_path, over)), "--out", str(out), "--quiet"])
    assert code == 3, err
    assert "body 'b' left the domain through its z- wall" in err and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "left the domain" in summary["reason"]
    assert (out / "frames" / "frame_00000.npz").is_file()


# ------------------------------------------------------------------------------ render


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    p = d / "scene.toml"
    p.write_text(tomli_w.dumps(deep_merge(BASE, {"simulation": {"duration": 0.1, "fps": 20}})))
    code, _, err = _cli(["run", str(p), "--out", str(d / "run"), "--quiet"])
    assert code == 0, err
    return d / "run"


def _copy_run(run_dir, tmp_path):
    import shutil

    dst = tmp_path / "run"
    shutil.copytree(run_dir, dst)
    return dst


@pytest.mark.parametrize("case", ["truncated-frame", "foreign-frame", "render-is-a-file", "tmin-nan", "tmax-inf",
                                  "tmin-above-tmax", "metrics-row-short", "metrics-not-a-number",
                                  "metrics-foreign", "scene-missing-key"])
def test_render_bad_input(run_dir, tmp_path, case):
    pytest.importorskip("matplotlib")
    run = _copy_run(run_dir, tmp_path)
    args, words = [], []
    if case == "truncated-frame":
        f = run / "frames" / "frame_00001.npz"
        f.write_bytes(f.read_bytes()[:200])
        words = ["frame_00001.npz", "truncated"]
    elif case == "foreign-frame":
        np.savez(run / "frames" / "frame_00001.npz", a=np.zeros(3))
        words = ["not a snowsim frame", "x, body, time"]
    elif case == "render-is-a-file":
        (run / "render").write_text("")
        words = ["exists and is not a folder"]
    elif case in ("tmin-nan", "tmax-inf"):
        args, words = (["--tmin", "nan"], ["--tmin"]) if case == "tmin-nan" else (["--tmax", "inf"], ["--tmax"])
        words.append("finite")
    elif case == "tmin-above-tmax":
        args, words = ["--tmin", "10", "--tmax", "-10"], ["must be below --tmax"]
    elif case.startswith("metrics"):
        lines = (run / "metrics.csv").read_text().splitlines()
        if case == "metrics-row-short":
            lines[2] = lines[2].rsplit(",", 3)[0]
            words = ["line 3 has", "values"]
        elif case == "metrics-not-a-number":
            lines[2] = lines[2].replace(",", ",abc,", 1).rsplit(",", 1)[0]
            words = ["line 3", "not a number"]
        else:
            lines = ["a,b", "1,2"]
            words = ["not a snowsim metrics file"]
        (run / "metrics.csv").write_text("\n".join(lines) + "\n")
    elif case == "scene-missing-key":
        text = (run / "scene.resolved.toml").read_text()
        (run / "scene.resolved.toml").write_text(text.replace("[domain]", "[domain_]"))
        words = ["scene.resolved.toml", "KeyError"]
    code, _, err = _cli(["render", str(run), "--quiet", "--no-video", "--engine", "matplotlib", *args])
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, err


def test_schema_into_a_closed_pipe():
    """`snowsim schema --markdown | head -1`: the reader leaves early; exit 141, no traceback."""
    p = subprocess.Popen([sys.executable, "-m", "snowsim", "schema", "--markdown"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()  # the reader is gone before the first write
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err


# ------------------------------------------------------------------------------ the generated corpus

# numbers near the scene's scale most of the time, so that placement checks are reached, and
# absurd ones (signs, zeros, huge, tiny, non-finite) often enough to reach every guard
near = st.floats(-0.05, 0.3, allow_nan=False)
absurd = st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e-9, 1e-5, 1e4, 1e9, 1e300, float("inf"), float("nan")])
number = st.one_of(near, near, near, absurd, st.integers(-3, 3))
positive = st.one_of(st.floats(0.005, 0.2), absurd)
vec = st.one_of(st.lists(number, min_size=3, max_size=3), st.lists(number, max_size=5), number, st.text(max_size=3))
posvec = st.one_of(st.lists(positive, min_size=3, max_size=3), vec)
phase = st.fixed_dictionaries({}, optional={"start": number, "velocity": vec, "angular_velocity": vec, "ramp": number})
body = st.fixed_dictionaries(
    {"shape": st.sampled_from(["box", "box", "sphere", "mesh", "cone"])},
    optional={"name": st.sampled_from(["a", "b", "shoe", ""]), "size": posvec, "radius": positive,
              "position": st.one_of(st.lists(st.floats(0.0, 0.2), min_size=3, max_size=3), vec),
              "rotation": st.one_of(st.lists(st.floats(-180, 180), min_size=3, max_size=3), vec),
              "velocity": vec, "angular_velocity": vec, "density": positive, "temperature": number,
              "mesh": st.sampled_from(["snowsim:shoe.obj", "snowsim:../x.obj", "snowsim:", "missing.stl", ""]),
              "scale": st.one_of(st.lists(st.sampled_from([1.0, 0.5, 2.0, 1e6, 1e-6, 0.0, -1.0]), min_size=3,
                                          max_size=3), vec),
              "fill": st.sampled_from(["solid", "shell", "hollow"]),
              "motion": st.sampled_from(["dynamic", "scripted", "free"]),
              "script": st.lists(phase, max_size=3)})
region = st.fixed_dictionaries(
    {"shape": st.sampled_from(["box", "box", "heightfield", "sphere"])},
    optional={"min": st.one_of(st.lists(st.floats(-0.01, 0.15), min_size=3, max_size=3), vec),
              "max": st.one_of(st.lists(st.floats(0.02, 0.25), min_size=3, max_size=3), vec),
              "wavelength": positive, "roughness": number, "seed": st.integers(-1, 2**33),
              "jitter": number, "velocity": vec, "temperature": number})
hostile = st.fixed_dictionaries({}, optional={
    "snow": st.fixed_dictionaries({}, optional={"spacing": st.one_of(st.sampled_from([0.01, 0.02, 0.015]), positive),
                                                "smoothing_ratio": number, "density": positive}),
    "domain": st.fixed_dictionaries({}, optional={"min": vec, "max": st.one_of(
        st.lists(st.floats(0.05, 0.4), min_size=3, max_size=3), vec), "walls": st.lists(
            st.sampled_from(["x-", "x+", "y-", "y+", "z-", "z+", "floor"]), max_size=7)}),
    "simulation": st.fixed_dictionaries({}, optional={"fps": number, "duration": number, "dt_max": number,
                                                      "dt_min": number, "precision": st.sampled_from(
                                                          ["float32", "float64", "float16"])}),
    "regions": st.lists(region, max_size=3),
    "bodies": st.lists(body, max_size=3),
})
# well-formed bodies at random places and sizes: overlapping, outside, touching, fine
_common = {"position": st.tuples(st.floats(0.02, 0.18), st.floats(0.02, 0.18), st.floats(0.11, 0.19)).map(list),
           "name": st.sampled_from(["a", "b", "c", "d"])}
_optional = {"rotation": st.lists(st.floats(-180, 180), min_size=3, max_size=3),
             "velocity": st.lists(st.floats(-5, 5), min_size=3, max_size=3), "temperature": st.floats(-30, 60)}
plausible_body = st.one_of(
    st.fixed_dictionaries({"shape": st.just("box"), "size": st.lists(st.floats(0.005, 0.06), min_size=3, max_size=3),
                           **_common}, optional=_optional),
    st.fixed_dictionaries({"shape": st.just("sphere"), "radius": st.floats(0.004, 0.03), **_common},
                          optional=_optional),
    st.fixed_dictionaries({"shape": st.just("mesh"), "mesh": st.just("snowsim:shoe.obj"), **_common},
                          optional={"scale": st.lists(st.floats(0.2, 0.6), min_size=3, max_size=3), **_optional}))
plausible_bodies = st.lists(plausible_body, min_size=1, max_size=3, unique_by=lambda b: b["name"])
plausible = st.fixed_dictionaries({"bodies": plausible_bodies}, optional={
    "snow": st.fixed_dictionaries({"spacing": st.sampled_from([0.01, 0.02, 0.0125])}),
    "simulation": st.fixed_dictionaries({"precision": st.sampled_from(["float32", "float64"])})})


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(over=st.one_of(hostile, plausible))
def test_hostile_scenes_never_crash(tmp_path, over):
    """Every generated scene is valid or refused with one line naming the file (exit 2); a valid
    one builds and takes two steps, or stops with a SimulationError. Never another exception."""
    cfg = copy.deepcopy(BASE)
    for k, v in over.items():
        cfg[k] = deep_merge(cfg[k], v) if isinstance(v, dict) and isinstance(cfg.get(k), dict) else v
    try:
        text = tomli_w.dumps(cfg)
    except (TypeError, ValueError):
        event("not representable in TOML")
        return
    p = tmp_path / "h.toml"
    p.write_text(text)
    t0 = time.perf_counter()
    code, _, err = _cli(["validate", str(p)])
    assert time.perf_counter() - t0 < 30.0, "validation hung"  # a hang guard, not a timing
    assert code in (0, 2), err
    if code == 2:
        assert err.count("\n") == 1 and str(p) in err and "Traceback" not in err, err
        field = err[len(f"snowsim: error: {p}: "):].split(": ")[0]
        detail = " " + err.split(": ")[4][:20] if field.startswith("bodies") else ""
        event("refused: " + field.split("[")[0].split(".")[0] + detail)  # pytest --hypothesis-show-statistics
        return
    scene = load_scene(p)
    if scene.particle_count() > 20_000:
        event("valid, large")
        return  # valid and large: building it is the ordinary path, tested elsewhere
    sim = snowsim.Simulation(scene)
    try:
        sim.step()
        sim.step()
        event(f"ran, {len(scene.config['bodies'])} bodies")
    except snowsim.SimulationError:
        event("ran, stopped by SimulationError")


def test_refused_scene_is_a_scene_error_in_the_api(tmp_path):
    """The library raises the same SceneError that the CLI prints (for notebooks and scripts)."""
    p = _write(tmp_path, {"bodies": [dict(BOX, name="a"), dict(BOX, name="a", position=[0.1, 0.1, 0.18])]})
    with pytest.raises(SceneError, match=r"bodies\[1\]\.name"):
        load_scene(p)

"""Bad input gives one clean line naming the file and the field, and exit code 2."""

import copy
import subprocess
import sys

import pytest
import tomli_w
from helpers import BASE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snowsim import SceneError, load_scene
from snowsim.cli import main


def write(tmp_path, cfg, name="scene.toml"):
    p = tmp_path / name
    p.write_text(tomli_w.dumps(cfg))
    return p


def mutate(path, value):
    """BASE with the key at ``path`` (tuple) set to value, or deleted when value is DELETE."""
    cfg = copy.deepcopy(BASE)
    node = cfg
    for k in path[:-1]:
        node = node.setdefault(k, {}) if isinstance(k, str) else node[k]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return cfg


DELETE = object()

CASES = [
    # (path, value, field named in the message, words that must appear)
    (("snow", "density"), -5.0, "snow.density", ["out of range", "[1, 2000]"]),
    (("snow", "density"), "heavy", "snow.density", ["must be a number"]),
    (("snow", "density"), True, "snow.density", ["must be a number"]),
    (("snow", "spacing"), 0.0, "snow.spacing", ["out of range"]),
    (("snow", "smoothing_ratio"), 10.0, "snow.smoothing_ratio", ["[1.2, 4]"]),
    (("snow", "viscosity", "model"), "bingham", "snow.viscosity.model", ["'papanastasiou'", "'paper'"]),
    (("snow", "viscosity", "flow_index"), 0.0, "snow.viscosity.flow_index", ["(0, 2]"]),
    (("snow", "viscosity", "yield_stress"), -1.0, "snow.viscosity.yield_stress", ["in [0, 1000000000]", "[Pa]"]),
    (("snow", "viscosity", "max_iterations"), 2.5, "snow.viscosity.max_iterations", ["integer"]),
    (("snow", "colour"), "white", "snow.colour", ["unknown key"]),
    (("snow", "densty"), 400.0, "snow.densty", ["did you mean 'density'"]),
    (("simulation", "fps"), 0, "simulation.fps", ["in [0.001, 100000]"]),
    (("simulation", "fps"), 1e-9, "simulation.fps", ["in [0.001, 100000]"]),
    (("simulation", "duration"), float("inf"), "simulation.duration", ["finite"]),
    (("simulation", "gravity"), [0, -9.81], "simulation.gravity", ["3 numbers"]),
    (("simulation", "gravity"), [0, 0, "down"], "simulation.gravity", ["3 numbers"]),
    (("simulation", "precision"), "float16", "simulation.precision", ["'float32'"]),
    (("simulation", "dt_min"), 0.1, "simulation.dt_min", ["dt_max"]),
    (("simulation",), "fast", "simulation", ["must be a table"]),
    (("domain", "min"), DELETE, "domain.min", ["required key is missing"]),
    (("domain", "max"), [0.2, 0.2, 0.01], "domain.max[2]", ["two support radii"]),
    (("domain", "walls"), ["z-", "floor"], "domain.walls", ["'z-'"]),
    (("domain", "walls"), ["z-", "z-"], "domain.walls", ["twice"]),
    (("domain", "wall", "friction"), -0.1, "domain.wall.friction", ["in [0, 10]"]),
    (("regions",), [], "regions", ["at least 1"]),
    (("regions",), DELETE, "regions", ["at least 1"]),
    (("regions",), {"shape": "box"}, "regions", ["array of tables"]),
    (("regions", 0, "shape"), "sphere", "regions[0].shape", ["'box'"]),
    (("regions", 0, "max"), [0.05, 0.15, 0.1], "regions[0].max[0]", ["greater than"]),
    (("regions", 0, "max"), [0.15, 0.15, 0.5], "regions[0]", ["inside the domain"]),
    (("regions", 0, "min"), [0.05, 0.05, 0.095], "regions[0]", ["no particle"]),
    (("regions", 0, "velocity"), [1, 2], "regions[0].velocity", ["3 numbers"]),
    (("scene",), "x", "scene", ["unknown key"]),
]


@pytest.mark.parametrize("path,value,field,words", CASES,
                         ids=[".".join(map(str, c[0])) + "=" + repr(c[1])[:12] for c in CASES])
def test_bad_scene_clean_error(tmp_path, capsys, path, value, field, words):
    p = write(tmp_path, mutate(path, value))
    code = main(["validate", str(p)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(p) in err and f": {field}:" in err
    for w in words:
        assert w in err, err


def test_toml_syntax_error(tmp_path, capsys):
    p = tmp_path / "broken.toml"
    p.write_text("[snow\ndensity = 4\n")
    assert main(["validate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "broken.toml" in err and "not valid TOML" in err and "line 1" in err


def test_missing_file_and_unknown_builtin(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nope.toml")]) == 2
    assert "no such scene file" in capsys.readouterr().err
    assert main(["run", "no-such-scene", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "built-ins: " in err and "snow-block" in err


def test_a_name_too_long_for_the_file_system_is_a_clean_error(capsys):
    # os.stat raises OSError (ENAMETOOLONG) for it: once a traceback from load_scene
    assert main(["validate", "x" * 400]) == 2
    assert "no such scene file or built-in scene" in capsys.readouterr().err


def test_a_scene_given_as_a_dict_is_validated_like_a_file():
    tables = {"simulation": {"duration": 0.2}, "domain": {"min": [0, 0, 0], "max": [0.1, 0.1, 0.1]},
              "regions": [{"shape": "box", "min": [0, 0, 0], "max": [0.05, 0.05, 0.05]}]}
    sc = load_scene(tables, {"simulation": {"fps": 10}})
    assert sc.config["simulation"]["duration"] == 0.2 and sc.config["simulation"]["fps"] == 10
    with pytest.raises(SceneError) as e:
        load_scene({**tables, "simulation": {"duration": -1.0}})
    assert e.value.field == "simulation.duration" and str(e.value).startswith("<dict>")
    with pytest.raises(SceneError, match="not a TOML table"):
        load_scene({"simulation": {"duration": None}})


def test_not_utf8(tmp_path, capsys):
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00name = 1")
    assert main(["validate", str(p)]) == 2
    assert "bin.toml" in capsys.readouterr().err


def test_bad_cli_arguments_exit_2(tmp_path):
    for args in (["run", "snow-block", "--out", str(tmp_path), "--duration", "-1"],
                 ["run", "snow-block", "--out", str(tmp_path), "--fps", "abc"],
                 ["run", "snow-block"], ["frobnicate"]):
        p = subprocess.run([sys.executable, "-m", "snowsim", *args], capture_output=True, text=True)
        assert p.returncode == 2, args
        assert "Traceback" not in p.stderr and "snowsim" in p.stderr


def test_output_folder_with_frames_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "frames").mkdir(parents=True)
    (out / "frames" / "frame_00000.npz").write_bytes(b"")
    p = write(tmp_path, BASE)
    assert main(["run", str(p), "--out", str(out), "--quiet", "--duration", "0.01"]) == 2
    assert "--overwrite" in capsys.readouterr().err


# ---------------------------------------------------------------- hypothesis

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                    st.text(max_size=8), st.lists(st.floats(-1, 1), max_size=4))


def paths(cfg, prefix=()):
    for k, v in cfg.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from paths(v, prefix + (k,))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for i, it in enumerate(v):
                yield from paths(it, prefix + (k, i))


ALL_PATHS = list(paths(BASE)) + [("snow", "viscosity", "yield_stress"), ("simulation", "dt_max")]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.sampled_from(ALL_PATHS), st.one_of(scalars, st.just(DELETE))),
                      min_size=1, max_size=4),
       extra=st.one_of(st.none(), st.text(min_size=1, max_size=6)))
def test_malformed_scenes_never_crash(tmp_path, edits, extra):
    """Any mix of wrong types, deleted keys, odd numbers and unknown keys is either a valid
    scene or a SceneError that names the file; never another exception."""
    cfg = copy.deepcopy(BASE)
    for path, value in edits:
        node = cfg
        try:
            for k in path[:-1]:
                node = node[k]
            if value is DELETE:
                node.pop(path[-1], None) if isinstance(node, dict) else None
            elif value is not None:
                node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue
    if extra:
        cfg[extra] = 1
    try:
        text = tomli_w.dumps(cfg)
    except (TypeError, ValueError):
        return  # not representable in TOML (e.g. NaN inside arrays is fine, None is not)
    p = tmp_path / "h.toml"
    p.write_text(text)
    try:
        load_scene(p)
    except SceneError as e:
        assert str(p) in str(e)

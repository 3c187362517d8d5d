"""End to end: `snowsim run` of every built-in scene, the output format, the API."""

import json
import subprocess
import sys

import numpy as np
import pytest

import snowsim
from snowsim import builtin_scenes, load_scene
from snowsim.cli import main


def test_scenes_command_lists_builtins(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name in ("snow-block", "dam-break", "heat-drop"):
        assert name in out


@pytest.mark.parametrize("name", sorted(builtin_scenes()))
def test_run_builtin_scene_end_to_end(tmp_path, name):
    out = tmp_path / name
    p = subprocess.run([sys.executable, "-m", "snowsim", "run", name, "--out", str(out), "--duration", "0.04",
                        "--fps", "50"], capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    assert "frame 2/2" in p.stderr  # progress display
    frames = sorted((out / "frames").glob("frame_*.npz"))
    assert [f.name for f in frames] == ["frame_00000.npz", "frame_00001.npz", "frame_00002.npz"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["frames"] == 3
    assert summary["simulated_time_s"] == pytest.approx(0.04)
    n = summary["particles"]["total"]
    assert n == load_scene(name).particle_count() and summary["steps"] > 0
    f = np.load(frames[-1])
    assert f["x"].shape == (n, 3) and f["v"].shape == (n, 3)
    assert f["rho"].shape == (n,) and f["p"].shape == (n,) and f["material"].shape == (n,)
    assert np.array_equal(f["body"] >= 0, f["material"] == 1) and float(f["time"]) == pytest.approx(0.04)
    assert f["T"].shape == (n,) and np.isfinite(f["T"]).all()
    assert f["body_position"].shape == (len(f["body_names"]), 3)
    assert np.isfinite(f["x"]).all()
    # the resolved scene reproduces the run's configuration
    again = load_scene(out / "scene.resolved.toml")
    assert again.config["simulation"]["duration"] == pytest.approx(0.04)
    assert again.config == load_scene(name, {"simulation": {"duration": 0.04, "fps": 50.0}}).config


def test_frames_keep_particle_identity(make_scene, tmp_path):
    """Row k of every frame is particle k although the solver reorders particles each step."""
    sim = snowsim.Simulation(make_scene({"sintering": {"enabled": False}, "regions": [
        {"shape": "box", "min": [0.05, 0.05, 0.0], "max": [0.1, 0.1, 0.05], "velocity": [0.2, 0, 0]}]}))
    x0 = sim.state.by_id("x").copy()
    sim.run(out=tmp_path / "o", progress=False, duration=0.02, fps=100)
    f1 = np.load(tmp_path / "o" / "frames" / "frame_00001.npz")
    # in 0.01 s a particle moves ~2 mm, far less than the 1 cm spacing: row k stays nearest to x0[k]
    d = np.linalg.norm(f1["x"] - x0, axis=1)
    assert d.max() < 0.004


def test_blow_up_stops_and_keeps_output(make_scene, tmp_path, capsys):
    """A run that needs a step below dt_min stops with exit 3, a message and the frames so far."""
    import tomli_w
    from helpers import BASE, deep_merge

    cfg = deep_merge(BASE, {"simulation": {"dt_min": 5e-4, "dt_max": 1e-3}, "regions": [
        {"shape": "box", "min": [0.05, 0.05, 0.05], "max": [0.15, 0.15, 0.15], "velocity": [0, 0, -30.0]}]})
    p = tmp_path / "boom.toml"
    p.write_text(tomli_w.dumps(cfg))
    code = main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 3
    assert "dt_min" in err and "unstable" in err and "Traceback" not in err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "failed" and "dt_min" in summary["reason"]
    assert (tmp_path / "o" / "frames" / "frame_00000.npz").exists()


def test_unconverged_implicit_solves_are_reported(tmp_path, capsys):
    """A pressure solve capped at one Jacobi sweep with an unreachable tolerance: the run completes (exit 0),
    summary.json counts the unconverged steps and the CLI warns, naming the fields to change, even --quiet."""
    import tomli_w
    from helpers import BASE, deep_merge

    cfg = deep_merge(BASE, {"simulation": {"duration": 0.02, "fps": 50, "pressure_solver": "implicit",
                                           "pressure_tolerance": 1e-8, "pressure_max_iterations": 1}})
    p = tmp_path / "capped.toml"
    p.write_text(tomli_w.dumps(cfg))
    code = main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    bad = summary["pressure_solver"]["unconverged_steps"]
    assert code == 0 and summary["status"] == "completed"
    assert 0 < bad <= summary["steps"] and summary["pressure_solver"]["iterations_max"] == 1
    assert 0.3 < summary["pressure_solver"]["relaxation_min"] <= 0.5  # ImplicitPressure.relaxation
    assert f"in {bad} of {summary['steps']} steps" in err and "simulation.pressure_max_iterations" in err


def test_python_api_step_and_run(make_scene, tmp_path):
    sim = snowsim.Simulation(make_scene())
    dt = sim.step()
    assert 0 < dt <= sim.model.time.dt_max and sim.state.time == pytest.approx(dt)
    summary = sim.run(out=None, progress=False, duration=0.01)  # runs on to t = 0.01 s
    assert summary["status"] == "completed"
    assert sim.state.time == pytest.approx(0.01)


def test_disk_full_stops_cleanly_and_keeps_complete_frames(make_scene, tmp_path, capsys, monkeypatch):
    """A frame that cannot be written (ENOSPC) stops the run with exit 4 and a message naming the
    file; the frames before it are complete, no partial file is left, the summary says why."""
    import errno

    import tomli_w
    from helpers import BASE, deep_merge

    import snowsim.output as output

    real_savez = np.savez
    calls = {"n": 0}

    def savez_until_full(path, **arrays):
        if "frame_" not in str(path):  # the checkpoint, written to memory first
            return real_savez(path, **arrays)
        calls["n"] += 1
        if calls["n"] > 2:  # frames 0 and 1 fit; frame 2 fills the disk half-way through
            with open(path, "wb") as f:
                f.write(b"partial")
            raise OSError(errno.ENOSPC, "No space left on device")
        real_savez(path, **arrays)

    monkeypatch.setattr(output.np, "savez", savez_until_full)
    p = tmp_path / "s.toml"
    p.write_text(tomli_w.dumps(deep_merge(BASE, {"simulation": {"duration": 0.04, "fps": 50}})))
    code = main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 4
    assert "frame_00002.npz" in err and "No space left on device" in err and "Traceback" not in err
    frames = sorted(f.name for f in (tmp_path / "o" / "frames").iterdir())
    assert frames == ["frame_00000.npz", "frame_00001.npz"]  # the partial frame 2 was removed
    assert np.load(tmp_path / "o" / "frames" / "frame_00001.npz")["x"].shape[1] == 3
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "failed" and "No space left on device" in summary["reason"]
    assert summary["frames"] == 2

"""Checkpoints and --resume: a run stopped anywhere and resumed ends bit-identical to one that was not.

The reference is the stomp scene run uninterrupted for 6 frames at 60 fps
(the heel strikes the snow at about 13 ms, so frames 1-6 are the impact).
Every interrupted variant below must give the same bytes in every frame
array and in metrics.csv (same thread count); the checkpoint also restores the
bodies' script state, the solvers' warm starts (pressure, viscous change) and
the carried eta, so any of those missing shows up as a changed frame.
"""

import copy
import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import snowsim
from snowsim.cli import main
from snowsim.output import OutputWriteError, RunWriter

FPS = 60
FRAMES = 6


def digest(run):
    """Hashes of every array of every frame and of metrics.csv."""
    out = {}
    for f in sorted((run / "frames").glob("frame_*.npz")):
        with np.load(f) as z:
            for k in sorted(z.files):
                out[f"{f.stem}/{k}"] = hashlib.sha256(z[k].tobytes()).hexdigest()
    out["metrics.csv"] = hashlib.sha256((run / "metrics.csv").read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "run"
    assert main(["run", "stomp", "--out", str(out), "--quiet", "--duration", str(FRAMES / FPS)]) == 0
    return digest(out)


def test_extending_a_completed_run(reference, tmp_path):
    """A run of 3 frames, then --resume --duration 6 frames: the same as 6 frames at once."""
    out = tmp_path / "run"
    assert main(["run", "stomp", "--out", str(out), "--quiet", "--duration", str(3 / FPS)]) == 0
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"
    assert main(["run", "stomp", "--out", str(out), "--quiet", "--resume", "--duration", str(FRAMES / FPS)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["resumed_from_frame"] == 3 and summary["frames"] == FRAMES + 1
    assert digest(out) == reference


def test_sigterm_during_the_impact_then_resume(reference, tmp_path):
    """SIGTERM while the heel presses into the snow: exit 143, summary "interrupted", a checkpoint;
    --resume finishes the run bit-identically."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "snowsim", "run", "stomp", "--out", str(out), "--quiet", "--duration",
           str(FRAMES / FPS), "--checkpoint-every", "2"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while not (out / "frames" / "frame_00002.npz").exists():
        assert p.poll() is None and time.time() < deadline, p.communicate()
        time.sleep(0.005)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    if p.returncode == 0:  # the run outran the signal: nothing to resume, the test says nothing
        pytest.fail("the run completed before SIGTERM arrived; make the run longer")
    assert p.returncode == 143, err
    assert "terminated by SIGTERM" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and "SIGTERM" in summary["reason"]
    assert (out / "checkpoint.npz").exists()
    assert main(["run", "stomp", "--out", str(out), "--quiet", "--resume", "--duration", str(FRAMES / FPS)]) == 0
    assert digest(out) == reference


def test_failed_write_then_resume(reference, tmp_path, monkeypatch):
    """A frame that cannot be written (disk full) stops the run; the checkpoint of the last frame written
    is kept, and a resume in a new process state (a new Simulation) completes it identically."""
    out = tmp_path / "run"
    real = RunWriter.write_frame

    def failing(self, k, state):
        if k == 4:
            raise OutputWriteError(f"{self.frames}/frame_00004.npz: cannot be written (No space left on device)")
        return real(self, k, state)

    monkeypatch.setattr(RunWriter, "write_frame", failing)
    scene = snowsim.load_scene("stomp", {"simulation": {"duration": FRAMES / FPS}})
    with pytest.raises(OutputWriteError):
        snowsim.Simulation(scene).run(out=out, progress=False, checkpoint_every=100)
    monkeypatch.setattr(RunWriter, "write_frame", real)
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"
    snowsim.Simulation(scene).run(out=out, progress=False, resume=True)
    assert digest(out) == reference


def test_interrupted_checkpoint_write_then_resume(reference, tmp_path, monkeypatch):
    """Ctrl-C while the checkpoint of frame 4 is being written (inside its write, before the rename):
    the temporary file is removed, the checkpoint on disk stays a complete one (frame 3's, then the
    stop's own save of frame 4), and a resume completes the run identically."""
    from snowsim import checkpoint, fileio

    out = tmp_path / "run"
    real, calls = fileio.os.fsync, []

    def interrupted(fd):
        calls.append(fd)
        if len(calls) == 5:  # frames 0, 1, 2, 3 written; the write of frame 4's checkpoint is cut short
            raise KeyboardInterrupt
        return real(fd)

    monkeypatch.setattr(fileio.os, "fsync", interrupted)
    scene = snowsim.load_scene("stomp", {"simulation": {"duration": FRAMES / FPS}})
    with pytest.raises(KeyboardInterrupt):
        snowsim.Simulation(scene).run(out=out, progress=False, checkpoint_every=1)
    monkeypatch.setattr(fileio.os, "fsync", real)
    assert not (out / "checkpoint.npz.tmp").exists()
    meta, _ = checkpoint.read(out / checkpoint.NAME)
    assert meta["frame"] == 4  # the stop saved the frame boundary it had reached
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    snowsim.Simulation(scene).run(out=out, progress=False, resume=True)
    assert digest(out) == reference


def test_corrupt_or_foreign_checkpoint_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "dam-break", "--out", str(out), "--quiet", "--duration", str(2 / 30)]) == 0
    # another scene's run folder
    code = main(["run", "stomp", "--out", str(out), "--quiet", "--resume", "--duration", "0.1"])
    assert code == 2 and "another scene" in capsys.readouterr().err
    # the same scene, a truncated checkpoint
    data = (out / "checkpoint.npz").read_bytes()
    (out / "checkpoint.npz").write_bytes(data[: len(data) // 2])
    code = main(["run", "dam-break", "--out", str(out), "--quiet", "--resume", "--duration", "0.1"])
    err = capsys.readouterr().err
    assert code == 2 and "not a readable snowsim checkpoint" in err and "Traceback" not in err
    # no checkpoint at all
    os.remove(out / "checkpoint.npz")
    code = main(["run", "dam-break", "--out", str(out), "--quiet", "--resume", "--duration", "0.1"])
    assert code == 2 and "no checkpoint" in capsys.readouterr().err


def test_resume_of_a_finished_run_without_a_longer_duration_says_so(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "dam-break", "--out", str(out), "--quiet", "--duration", str(2 / 30)]) == 0
    code = main(["run", "dam-break", "--out", str(out), "--quiet", "--resume", "--duration", str(2 / 30)])
    assert code == 2 and "longer --duration" in capsys.readouterr().err


def test_a_deep_copy_of_a_simulation_continues_as_the_original():
    """copy.deepcopy(sim) (to branch a run, e.g. for a parameter study from one state) gives a
    simulation that steps bit-identically with the original and leaves the original alone.  A stage
    that kept a lambda closing over its buffers made the copy write its contact forces into the
    original's buffer: 0.13 mm between the two boxes 0.1 s later."""
    a = snowsim.Simulation(snowsim.load_scene("heat-drop"))
    a.advance(0.1)  # the box on the snow: contacts, bonds, implicit solves all active
    b = copy.deepcopy(a)
    for _ in range(15):
        a.step()
        b.step()
    for name in a.state.specs:
        np.testing.assert_array_equal(getattr(b.state, name), getattr(a.state, name), err_msg=name)
    np.testing.assert_array_equal(b.state.bodies.X, a.state.bodies.X)


def test_a_checkpoint_carries_the_last_step_for_the_growth_limit(tmp_path):
    """heat-drop limits each step to 1.5x the one before (simulation.max_step_growth): restored from a
    checkpoint written in the impact, where the approach limit's short steps are growing back, a run
    takes the same steps as the original (State.last_dt is checkpointed; without it the first step
    after the restore would jump to full length)."""
    from snowsim import checkpoint
    from snowsim.metrics import AdhesionMetrics

    a = snowsim.Simulation(snowsim.load_scene("heat-drop"))
    while not (a.state.time > 0.09 and a.last_limiter == "growth"):
        a.step(0.2)
    metrics = AdhesionMetrics(a.model.metrics, list(a.state.bodies.names))
    path = tmp_path / "checkpoint.npz"
    checkpoint.write(path, checkpoint.snapshot(a, 3, metrics))
    b = snowsim.Simulation(snowsim.load_scene("heat-drop"))
    meta, arrays = checkpoint.read(path)
    checkpoint.restore(b, meta, arrays, AdhesionMetrics(b.model.metrics, list(b.state.bodies.names)))
    assert b.state.last_dt == a.state.last_dt > 0.0
    for _ in range(6):
        assert b.step(0.2) == a.step(0.2)
    np.testing.assert_array_equal(b.state.x, a.state.x)

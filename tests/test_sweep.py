"""``snowsim sweep`` on real Dask: a LocalCluster of 2 single-threaded workers.

Each point is an ordinary run, so a point run by the sweep must equal the same
scene run by ``snowsim run`` at the same thread count, bit for bit (the run is
deterministic at a fixed thread count: test_resume).  The scene is a 0.05 s
drop of a warm box on a 427-particle block, about 1.5 s a point.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from helpers import read_frames

import snowsim
from snowsim.cli import main
from snowsim.sweeps import dask_distributed

pytest.importorskip("distributed")

SMALL = """
name = "small"
description = "a warm box dropped on a small block"
[simulation]
duration = 0.05
fps = 100
[domain]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.12]
[snow]
spacing = 0.01
[[regions]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.04]
[[bodies]]
name = "box"
shape = "box"
size = [0.03, 0.03, 0.03]
position = [0.05, 0.05, 0.07]
velocity = [0.0, 0.0, -1.0]
temperature = 5.0
"""

SETS = ["--set", "snow.temperature=-10,0", "--set", "bodies[0].velocity[2]=-1,-2"]
NAMES = [f"snow.temperature={t},bodies[0].velocity[2]={v}" for t in (-10, 0) for v in (-1, -2)]


@pytest.fixture
def small(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return p


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster for the API tests (each point 1 Numba thread), reached by its address."""
    from distributed import Client, LocalCluster

    env = {k: "1" for k in ("SNOWSIM_THREADS", "NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
    lc = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", env=env)
    client = Client(lc)
    yield lc, client
    client.close()
    lc.close()


def _sweep_cli(args, **kw):
    return subprocess.run([sys.executable, "-m", "snowsim", "sweep", *args], capture_output=True, text=True,
                          timeout=300, **kw)


def _table(out):
    with open(out / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f))


def _journal(out):
    return [json.loads(line) for line in (out / "sweep.jsonl").read_text().splitlines()]


def test_sweep_equals_runs_one_by_one(small, tmp_path):
    """4 points on the default LocalCluster (2 workers x 1 thread): every point completes, the table
    has one row per point with its swept values, and each point's metrics.csv and frames are
    bit-identical to ``snowsim run --threads 1`` of its scene.resolved.toml."""
    out = tmp_path / "sweep"
    p = _sweep_cli([str(small), *SETS, "--out", str(out), "--workers", "2"])
    assert p.returncode == 0, p.stderr
    assert "LocalCluster of 2 worker(s), 1 Numba thread(s)" in p.stderr
    assert "Warning" not in p.stderr and "Traceback" not in p.stderr, p.stderr
    rows = _table(out)
    assert [r["point"] for r in rows] == NAMES
    assert [(float(r["snow.temperature"]), float(r["bodies[0].velocity[2]"])) for r in rows] == \
        [(-10, -1), (-10, -2), (0, -1), (0, -2)]
    assert all(r["status"] == "completed" for r in rows)
    assert (out / "sweep.png").stat().st_size > 10_000
    # the same points, one after another with `snowsim run --threads 1` (the CLI's main, in this process)
    import numba

    alone = tmp_path / "alone"
    before = numba.get_num_threads()
    try:
        for n in NAMES:
            args = ["run", str(out / "runs" / n / "scene.resolved.toml"), "--out", str(alone / n), "--threads", "1",
                    "--quiet"]
            assert main(args) == 0
    finally:
        numba.set_num_threads(before)
    for r in rows:
        n = r["point"]
        run, ref = out / "runs" / n, alone / n
        assert (run / "metrics.csv").read_text() == (ref / "metrics.csv").read_text(), n
        fa, fb = read_frames(run), read_frames(ref)
        assert len(fa) == len(fb) == 6
        for a, b in zip(fa, fb, strict=True):
            assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["T"], b["T"]), n
        s = json.loads((ref / "summary.json").read_text())
        assert s["threading"]["threads"] == 1
        assert json.loads((run / "summary.json").read_text())["threading"]["threads"] == 1
        fin = s["adhesion"]["final"]
        assert float(r["T_snow_mean"]) == fin["T_snow_mean"]
        assert float(r["footprint_depth"]) == fin["footprint_depth"]
        assert float(r["max_attached_mass[box]"]) == s["adhesion"]["max_attached_mass"]["box"]["value"]
        assert int(r["steps"]) == s["steps"]
    # the warmer snow ends warmer (a check that the swept key reached the runs)
    assert float(rows[2]["T_snow_mean"]) > float(rows[0]["T_snow_mean"]) + 5


def test_failed_point_is_recorded_and_others_complete(small, tmp_path, cluster):
    """A box thrown down at 10 km/s would need steps below dt_min to meet the snow (the approach
    limit; SimulationError): that point is failed with the reason, the other completes; a re-run
    re-runs only the failed one."""
    lc, client = cluster
    out = tmp_path / "sweep"
    rows = snowsim.sweep(str(small), {"bodies[0].velocity[2]": [-1.0, -1e4]}, out, scheduler=lc.scheduler_address,
                         frames=False, progress=False)
    assert [r["status"] for r in rows] == ["completed", "failed"]
    assert "limited by approach" in rows[1]["reason"] and "dt_min" in rows[1]["reason"], rows[1]["reason"]
    assert not (out / "runs" / rows[0]["point"] / "frames").exists()  # --no-frames
    failed_summary = json.loads((out / "runs" / rows[1]["point"] / "summary.json").read_text())
    assert failed_summary["status"] == "failed"
    table = _table(out)
    assert [t["status"] for t in table] == ["completed", "failed"] and table[1]["reason"] == rows[1]["reason"]
    again = snowsim.sweep(str(small), {"bodies[0].velocity[2]": [-1.0, -1e4]}, out,
                          scheduler=lc.scheduler_address, frames=False, progress=False)
    assert [r["status"] for r in again] == ["completed", "failed"]
    events = [(e["point"], e["event"]) for e in _journal(out)]
    assert events.count((rows[0]["point"], "completed")) == 1
    assert events.count((rows[0]["point"], "skipped")) == 1
    assert events.count((rows[1]["point"], "failed")) == 2


def test_killed_worker_loses_only_its_point(small, tmp_path, cluster):
    """SIGKILL the worker running a point: Dask runs the point again on a new worker; every point
    completes exactly once, and the killed point's partial folder is replaced."""
    lc, client = cluster
    out = tmp_path / "sweep"
    killed = {}

    def kill_first_running():
        deadline = time.time() + 120
        while time.time() < deadline and not killed:
            for addr, keys in client.processing().items():
                if keys:
                    pid = client.run(os.getpid, workers=[addr])[addr]
                    time.sleep(0.5)  # into the run
                    os.kill(pid, signal.SIGKILL)
                    killed["pid"] = pid
                    return
            time.sleep(0.05)

    t = threading.Thread(target=kill_first_running)
    t.start()
    rows = snowsim.sweep(str(small), {"snow.temperature": "-10:0:3"}, out, scheduler=lc.scheduler_address,
                         frames=False, progress=False)
    t.join()
    assert killed, "no point was seen running"
    assert [r["status"] for r in rows] == ["completed"] * 3
    events = [(e["point"], e["event"]) for e in _journal(out)]
    for r in rows:
        assert events.count((r["point"], "completed")) == 1
        assert json.loads((out / "runs" / r["point"] / "summary.json").read_text())["status"] == "completed"


def test_interrupted_sweep_resumes(small, tmp_path, cluster):
    """SIGTERM the sweep (on an existing cluster) after its first point: exit 143, the finished
    points in sweep.csv, the rest interrupted.  The cluster's workers go on with the points they
    were running; the same command again skips those that finished (or waits for a point's lock
    and takes its result), runs only the rest, and no point completes twice."""
    lc, client = cluster
    out = tmp_path / "sweep"
    args = [str(small), "--set", "snow.temperature=-12:0:4", "--out", str(out), "--scheduler", lc.scheduler_address,
            "--no-frames"]
    p = subprocess.Popen([sys.executable, "-m", "snowsim", "sweep", *args], stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 180
    while time.time() < deadline and p.poll() is None:
        if (out / "sweep.jsonl").exists() and '"completed"' in (out / "sweep.jsonl").read_text():
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 143, err
    assert "run the same command again" in err
    first = _table(out)
    first_events = _journal(out)
    done = [r["point"] for r in first if r["status"] == "completed"]
    assert 1 <= len(done) < 4, first
    assert {r["status"] for r in first if r["point"] not in done} == {"interrupted"}
    q = _sweep_cli(args)
    assert q.returncode == 0, q.stderr
    assert "Warning" not in q.stderr and "Traceback" not in q.stderr, q.stderr
    if "all completed before, nothing to run" in q.stderr:  # the workers finished every point meanwhile
        before = 4
    else:
        before = int(q.stderr.split(" completed before)")[0].rsplit("(", 1)[1])
    assert len(done) <= before <= 4, q.stderr  # and those the workers finished after the SIGTERM
    rows = _table(out)
    assert [r["status"] for r in rows] == ["completed"] * 4
    events = [(e["point"], e["event"]) for e in _journal(out)]
    second = [(e["point"], e["event"]) for e in _journal(out)][len(first_events):]
    for r in rows:
        n = r["point"]
        assert events.count((n, "completed")) <= 1, events  # never run to completion twice
        if n in done:
            assert second.count((n, "skipped")) == 1 and (n, "completed") not in second
        else:  # run by the second sweep, or finished by the worker after the SIGTERM and skipped
            assert second.count((n, "completed")) + second.count((n, "skipped")) == 1, second
        assert json.loads((out / "runs" / n / "summary.json").read_text())["status"] == "completed"


@pytest.mark.parametrize("args, words", [
    (["--set", "snow.temprature=-5"], ["snow.temprature", "did you mean 'temperature'"]),
    (["--set", "snow.temperature=-500,0"], ["--set snow.temperature=-500", "out of range"]),
    (["--set", "snow.temperature"], ["--set 'snow.temperature'", "KEY=VALUES"]),
    (["--set", "snow.temperature=0:1:0"], ["snow.temperature", "count"]),
    (["--set", "snow.temperature=1,1"], ["snow.temperature", "twice"]),
    (["--set", "bodies[2].temperature=1"], ["bodies[2]", "1 [[bodies]]"]),
    (["--set", "snow.temperature=1", "--set", "snow.temperature=2"], ["snow.temperature", "given twice"]),
    (["--set", "snow.temperature=1", "--metric", "mass"], ["--metric 'mass'", "max_attached_mass[box]"]),
    (["--set", "snow.temperature=1", "--workers", str(dask_distributed.cores() + 1)], ["--workers", "cores"]),
    (["--set", "snow.temperature=1", "--scheduler", "tcp://127.0.0.1:9"], ["--scheduler tcp://127.0.0.1:9",
                                                                            "cannot reach"]),
    ([], ["at least one --set"]),
])
def test_bad_sweep_is_refused_before_anything_starts(small, tmp_path, capsys, monkeypatch, args, words):
    """A clear message naming the key, option or address; exit 2; no sweep folder."""
    monkeypatch.setattr(dask_distributed, "CONNECT_TIMEOUT_S", 2.0)
    out = tmp_path / "sweep"
    assert main(["sweep", str(small), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


def test_key_paths_and_values():
    """--set values: ranges with both ends, lists of numbers, words and arrays; vector components."""
    from snowsim.sweeps.plan import parse_set, point_name

    assert parse_set("snow.temperature=-20:0:6").values == (-20, -16, -12, -8, -4, 0)
    assert parse_set("a.b=0:1:3").values == (0, 0.5, 1)
    assert parse_set("a.b=0.1:0.3:3").values == (0.1, 0.2, 0.3)  # 12 digits: 0.30000000000000004 -> 0.3
    assert parse_set("simulation.pressure_solver=explicit,implicit").values == ("explicit", "implicit")
    assert parse_set("bodies[0].velocity=[0,0,-1],[0,0,-2]").values == ([0, 0, -1], [0, 0, -2])
    assert point_name({"bodies[0].velocity": [0, 0, -1], "name": "a b/c"}) == \
        "bodies[0].velocity=[0;0;-1],name=a%20b%2Fc"
    sc = snowsim.load_scene("stomp", settings=[("bodies[0].script[3].velocity[2]", 0.3)])
    assert sc.config["bodies"][0]["script"][3]["velocity"] == [0.05, 0.0, 0.3]

"""The threading layer and thread count snowsim runs with are its own choice, reported in summary.json.

.ci/run installs Debian's libtbb12, so these run on a machine where Numba, left
alone, would take Intel TBB (the layer that ran steps 3-4x slower and hung
after the run on a shared machine, docs/performance.md).
"""

import json
import subprocess
import sys

import pytest

from snowsim.cli import main

PROBE = """
import numba, numpy as np
@numba.njit(parallel=True)
def f(a):
    s = 0.0
    for i in numba.prange(a.shape[0]):
        s += a[i]
    return s
f(np.ones(8))
print(numba.threading_layer())
"""


def layer_available(name: str) -> bool:
    mod = {"tbb": "tbbpool", "omp": "omppool", "workqueue": "workqueue"}[name]
    return subprocess.run([sys.executable, "-c", f"from numba.np.ufunc import {mod}"],
                          capture_output=True).returncode == 0


def run_summary(tmp_path, *extra, env=None):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "snowsim", "run", "dam-break", "--out", str(out), "--quiet",
           "--duration", str(1 / 30), *extra]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    return p, (json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else None)


def test_default_layer_is_never_tbb_where_numba_alone_would_take_it(tmp_path):
    """snowsim's default: omp where it loads, else workqueue, whatever Numba alone would take."""
    plain = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True).stdout.strip()
    if layer_available("tbb"):
        assert plain == "tbb"  # what Numba alone does on this machine: the case this guards against
    p, summary = run_summary(tmp_path)
    assert p.returncode == 0, p.stderr
    assert summary["threading"]["layer"] == ("omp" if layer_available("omp") else "workqueue")
    assert 1 <= summary["threading"]["threads"] <= summary["threading"]["max_threads"]


@pytest.mark.parametrize("layer", ["workqueue", "tbb"])
def test_layer_and_threads_can_be_chosen(tmp_path, layer):
    if not layer_available(layer):
        pytest.skip(f"Numba's {layer} layer cannot be loaded here (its library is not installed)")
    p, summary = run_summary(tmp_path, "--threading-layer", layer, "--threads", "1")
    assert p.returncode == 0, p.stderr
    assert summary["threading"]["layer"] == layer and summary["threading"]["threads"] == 1


def test_thread_count_from_the_environment_leaves_the_layer_free(tmp_path):
    """$SNOWSIM_THREADS is read at import, but applying it there would launch Numba's pool and fix
    the layer: --threading-layer then failed with "Numba already runs 'omp'"."""
    import os

    env = dict(os.environ, SNOWSIM_THREADS="1")
    p, summary = run_summary(tmp_path, "--threading-layer", "workqueue", env=env)
    assert p.returncode == 0, p.stderr
    assert summary["threading"]["layer"] == "workqueue" and summary["threading"]["threads"] == 1
    probe = "import snowsim, numba; snowsim.Simulation('dam-break'); print(numba.get_num_threads())"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=600)
    assert done.stdout.split()[-1] == "1", done.stderr  # a Simulation applies it
    # so does a mesh's voxelisation (a parallel kernel) run before any Simulation, as particle_count does
    probe = "import snowsim, numba; snowsim.load_scene('stomp').particle_count(); print(numba.get_num_threads())"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=600)
    assert done.stdout.split()[-1] == "1", done.stderr


def test_bad_threading_settings_are_clear_errors(tmp_path, capsys, monkeypatch):
    code = main(["run", "snow-block", "--out", str(tmp_path / "a"), "--quiet", "--threads", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "--threads" in err and "[1, " in err
    monkeypatch.setenv("SNOWSIM_THREADING_LAYER", "bogus")
    code = main(["run", "snow-block", "--out", str(tmp_path / "b"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "SNOWSIM_THREADING_LAYER" in err and "workqueue" in err and "bogus" in err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()  # nothing written

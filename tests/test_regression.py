"""Bit-identity guard: every built-in scene, run for a few frames, gives the frames stored here.

A refactor that is meant to change no arithmetic (moving code, new module
boundaries, launchers replaced) must leave every frame bit-identical at the
same thread count.  The stored values are SHA-256 hashes of every array of
every frame file and of ``metrics.csv``, keyed by the host CPU (``llvmlite``'s
name for it), the Numba thread count and threading layer: the neighbour-pair
kernels use fast-math reassociation and parallel reductions, so the last bits
depend on all three.  On a machine or thread count with no stored hashes the frames are
compared with coarse checksums instead (sum of |a| per array, relative 1e-3) of
the arrays that rounding in another order barely moves (``ROBUST``: positions,
densities, temperatures, the bodies' poses), which still catches a changed force
or step.  Velocities and pressures are not compared there: measured between two
CPUs (znver1 against the rocketlake sums stored), heat-drop's snow velocities
differed by 3 % and its box's angular velocity by 78 % four frames after the
impact, and snow-block's velocities by 9 % in three frames, while x, rho and T
stayed within 1e-4.

After a change that is *meant* to alter results, regenerate (and say why in
the commit):  ``python tests/test_regression.py --update [CASE ...]``; on another
machine with unchanged arithmetic, ``--add-hashes [CASE ...]`` stores its hashes too.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import snowsim  # noqa: F401 - first: it chooses Numba's threading layer before any parallel kernel runs

DATA = Path(os.environ.get("SNOWSIM_REGRESSION_DATA", Path(__file__).parent / "data" / "regression.json"))

EXPLICIT = {"simulation": {"pressure_solver": "explicit", "contact_solver": "explicit"}}

CASES = {
    "dam-break": ("dam-break", None, 3),
    "heat-drop": ("heat-drop", None, 4),  # the box lands at about 0.1 s
    "snow-block": ("snow-block", None, 3),
    "stomp": ("stomp", None, 4),  # the heel touches at about 13 ms
    # the other solver variants, with bodies: explicit pressure and contacts (eta lagged, not carried)
    "stomp-explicit": ("stomp", EXPLICIT, 2),
    # explicit viscosity (capped low and one short frame: its step is bound by h^2 rho / eta_max)
    "snow-block-explicit-viscosity": ("snow-block", {"simulation": {"fps": 300}, "snow": {"viscosity": {
        "integration": "explicit", "max_viscosity": 300.0}}}, 1),
}
"""Case -> (built-in scene, overrides, frames run)."""

ROBUST = ("x", "rho", "T", "body_position", "body_orientation", "time", "frame", "body", "material")
"""The arrays the coarse checksums compare (those within 1e-4 between CPUs, see above)."""

THREADS = 2
"""Numba threads of the run (the fewest of this and the machine's)."""


def machine_key(threads: int) -> str:
    """Host CPU, thread count and Numba threading layer (its scheduler splits the parallel sums)."""
    import llvmlite.binding as llvm
    import numba

    return f"{llvm.get_host_cpu_name()}-{threads}threads-{numba.threading_layer()}"


def run_case(case: str, out: Path, frames: int | None = None) -> dict:
    """Run ``CASES[case]`` (or its first ``frames``) into ``out``; per file and array: its hash and sum |a|."""
    from helpers import deep_merge

    name, over, case_frames = CASES[case]
    frames = frames or case_frames
    fps = snowsim.load_scene(name, over).config["simulation"]["fps"]
    scene = snowsim.load_scene(name, deep_merge(over or {}, {"simulation": {"duration": frames / fps}}))
    snowsim.Simulation(scene).run(out=out, progress=False)
    result = {}
    for f in sorted((out / "frames").glob("frame_*.npz")):
        with np.load(f) as z:
            for key in sorted(z.files):
                a = z[key]
                digest = hashlib.sha256(a.tobytes()).hexdigest()[:16]
                size = float(np.abs(a.astype(np.float64)).sum()) if a.dtype.kind in "fiub" else 0.0
                result[f"{f.stem}/{key}"] = [digest, size]
    text = (out / "metrics.csv").read_bytes()
    result["metrics.csv"] = [hashlib.sha256(text).hexdigest()[:16], 0.0]
    return result


def _threads():
    import numba

    return min(THREADS, numba.config.NUMBA_NUM_THREADS)


@pytest.mark.parametrize("name", sorted(CASES))
def test_builtin_scene_frames_unchanged(name, tmp_path):
    import numba

    stored = json.loads(DATA.read_text())
    threads = _threads()
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        got = run_case(name, tmp_path)
    finally:
        numba.set_num_threads(old)
    exact = stored["hashes"].get(machine_key(threads), {}).get(name)  # the key after the run: layer known
    coarse = stored["coarse"][name]
    assert sorted(got) == sorted(coarse), "the frames hold other files or arrays than stored"
    if exact is not None:
        changed = [k for k in exact if exact[k] != got[k][0]]
        assert not changed, f"{name}: {len(changed)} arrays differ bitwise, first: {changed[:5]}"
    else:  # another CPU or thread count: the sums of the robust arrays within float32 reordering noise
        for k, size in coarse.items():
            if k.split("/")[-1] in ROBUST:
                assert got[k][1] == pytest.approx(size, rel=1e-3, abs=1e-9), k


@pytest.mark.slow  # 140-150 s on 2 cores, nearly all compilation: run it after a Numba upgrade or a FASTMATH change
def test_fresh_compilation_matches_cache(tmp_path):
    """A kernel compiled in this process and the same kernel loaded from Numba's cache give the
    same bits.  Not a given: with parallel loops and the fast-math flags reassoc and nsz together,
    Numba 0.68's fresh and cached machine code summed the pairs of the hourglass control and of the
    sintering force in different orders (``snowsim.physics.FASTMATH``).  A run's bits then depended on
    whether its kernels had been compiled before: the stored frames above passed or failed with
    the cache's state, and a resumed run (new process, cached kernels) left the bits of the run it
    continued (first process, fresh kernels).  Two processes on one empty cache directory: the
    first compiles every kernel of every case and writes it, the second loads them; one frame of
    each case (the compilation is most of the time: 120-140 s and 10 s on 2 cores, 2026-12-22)."""
    import subprocess

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    runs = []
    for _ in range(2):
        done = subprocess.run([sys.executable, __file__, "--hashes"], env=env, cwd=Path(__file__).parent,
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        runs.append(json.loads(done.stdout))
    assert any((tmp_path / "numba").rglob("*.nbi")), "the first process wrote no cache"
    for name in CASES:
        fresh, cached = runs[0][name], runs[1][name]
        changed = [k for k in fresh if fresh[k] != cached[k]]
        assert not changed, f"{name}: {len(changed)} arrays differ between fresh and cached kernels: {changed[:5]}"


def hashes(names):
    """Print {case: {array: hash}} of one frame of each of ``names`` as JSON
    (test_fresh_compilation_matches_cache)."""
    import numba

    numba.set_num_threads(_threads())
    out = {}
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            out[name] = {k: v[0] for k, v in run_case(name, Path(tmp), frames=1).items()}
    print(json.dumps(out))


def _named_cases():
    """(case, run_case's result, threads) for each case named on the command line (default: all)."""
    import numba

    threads = _threads()
    numba.set_num_threads(threads)
    only = [a for a in sys.argv[1:] if a in CASES]
    for name in only or sorted(CASES):
        with tempfile.TemporaryDirectory() as tmp:
            yield name, run_case(name, Path(tmp)), threads


def update():
    """Regenerate the stored hashes for this machine and thread count (coarse sums too); the
    regenerated cases' hashes of other machines are dropped (they describe the old arithmetic,
    and those machines fall back to the coarse sums until regenerated there)."""
    stored = json.loads(DATA.read_text()) if DATA.exists() else {"hashes": {}, "coarse": {}}
    for name, got, threads in _named_cases():
        for machine in stored["hashes"].values():
            machine.pop(name, None)
        stored["hashes"].setdefault(machine_key(threads), {})[name] = {k: v[0] for k, v in got.items()}
        stored["coarse"][name] = {k: v[1] for k, v in got.items()}
        print(f"{name}: {len(got)} arrays", file=sys.stderr)
    stored["hashes"] = {k: v for k, v in stored["hashes"].items() if v}
    DATA.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n")


def add_hashes():
    """Store this machine's hashes of the named cases (default: all) beside the other machines'
    ones, leaving those and the coarse sums alone: for a new machine when the arithmetic has not
    changed (the coarse sums must pass here first)."""
    stored = json.loads(DATA.read_text())
    for name, got, threads in _named_cases():
        coarse = stored["coarse"][name]
        bad = [k for k, size in coarse.items() if k.split("/")[-1] in ROBUST
               and abs(got[k][1] - size) > 1e-3 * abs(size) + 1e-9]
        if bad or sorted(got) != sorted(coarse):
            sys.exit(f"{name}: the coarse sums do not match here ({bad[:5]}): not stored")
        stored["hashes"].setdefault(machine_key(threads), {})[name] = {k: v[0] for k, v in got.items()}
        print(f"{name}: {len(got)} arrays", file=sys.stderr)
    DATA.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    if "--update" in sys.argv:
        update()
    elif "--add-hashes" in sys.argv:
        add_hashes()
    elif "--hashes" in sys.argv:
        hashes([a for a in sys.argv[1:] if a in CASES] or sorted(CASES))
    else:
        print(__doc__)

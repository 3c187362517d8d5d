"""The exported files opened by the real programs: ParaView's pvpython and Blender (headless).

Each test runs where its program is installed and is skipped elsewhere (Debian: `apt install
paraview blender xvfb`; Blender with a USD importer: `pip install bpy` in a Python 3.11
environment, named by $SNOWSIM_BLENDER).  The programs report what they read as JSON on their
last line; the test compares it with the frames.
"""

import json
import os
import shutil
import subprocess

import numpy as np
import pytest
import tomli_w
from helpers import BASE, deep_merge
from helpers import read_frames as frames

from snowsim.cli import main

pytest.importorskip("meshio")
pytest.importorskip("pxr")
pytest.importorskip("pysplashsurf")

BODY = {"name": "box", "shape": "box", "size": [0.04, 0.04, 0.04], "position": [0.1, 0.1, 0.13],
        "temperature": 40.0}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("programs")
    p = d / "scene.toml"
    p.write_text(tomli_w.dumps(deep_merge(BASE, {"simulation": {"duration": 0.1, "fps": 40}, "bodies": [BODY]})))
    assert main(["run", str(p), "--out", str(d / "run"), "--quiet", "--export", "vtk,ply,usd", "--surface"]) == 0
    return d / "run"


def _report(cmd, timeout=300):
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return json.loads([line for line in p.stdout.splitlines() if line.startswith("{")][-1])


PVPYTHON = """
import json, sys
from paraview.simple import PVDReader
r = PVDReader(FileName=sys.argv[1])
r.UpdatePipelineInformation()
times = list(r.TimestepValues)
r.UpdatePipeline(times[-1])
rng = r.PointData["T"].GetRange()
print(json.dumps({"times": times, "T": list(rng), "points": r.GetDataInformation().GetNumberOfPoints()}))
"""


def test_paraview_reads_the_time_series(run, tmp_path):
    exe = shutil.which("pvpython")
    if not exe:
        pytest.skip("ParaView's pvpython is not installed (apt install paraview)")
    script = tmp_path / "pv.py"
    script.write_text(PVPYTHON)
    got = _report([exe, "--force-offscreen-rendering", str(script), str(run / "export" / "run.pvd")])
    fr = frames(run)
    np.testing.assert_allclose(got["times"], [float(f["time"]) for f in fr])
    last = fr[-1]
    # the last time step's blocks: particles, the box and the surface, whose T stays within the particles'
    assert got["T"][0] >= float(last["T"].min()) - 1e-4 and got["T"][1] == pytest.approx(float(last["T"].max()))
    assert got["points"] > len(last["x"]) + 8


BLENDER = """
import json, sys, bpy
args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
usd, ply, frame = args[0], args[1], int(args[2])
bpy.ops.wm.read_factory_settings(use_empty=True)
out = {"version": list(bpy.app.version)}
if bpy.app.version >= (3, 6, 0):
    bpy.ops.wm.ply_import(filepath=ply)
else:
    bpy.ops.import_mesh.ply(filepath=ply)
o = bpy.context.selected_objects[0]
out["ply_vertices"], out["ply_faces"] = len(o.data.vertices), len(o.data.polygons)
bpy.data.objects.remove(o)
if "usd_import" in dir(bpy.ops.wm):
    bpy.ops.wm.usd_import(filepath=usd)
    sc = bpy.context.scene
    out["frames"] = [sc.frame_start, sc.frame_end]
    sc.frame_set(frame)
    box = [o for o in bpy.data.objects if o.name.startswith("box") and o.type == "MESH"][0]
    out["box"] = list(box.matrix_world.translation)
    dg = bpy.context.evaluated_depsgraph_get()
    snow = bpy.data.objects["Snow"].evaluated_get(dg)
    out["snow_points"] = len(snow.data.points) if hasattr(snow.data, "points") else len(snow.data.vertices)
print(json.dumps(out))
"""


def _blenders():
    """Every Blender found: $SNOWSIM_BLENDER (a Blender, or a Python with the bpy module) and
    `blender` on the PATH (Debian's, without a USD importer)."""
    found = {}
    for exe in (os.environ.get("SNOWSIM_BLENDER"), shutil.which("blender")):
        # abspath, not realpath: a venv's python is a link to an interpreter without the venv's bpy
        if exe and os.path.abspath(exe) not in found.values():
            found["bpy" if "python" in os.path.basename(exe) else "blender"] = os.path.abspath(exe)
    return found


@pytest.mark.parametrize("which", ["blender", "bpy"])
def test_blender_imports_the_ply_and_the_usd(run, tmp_path, which):
    exe = _blenders().get(which)
    if not exe:
        pytest.skip(f"no {which} here (apt install blender; pip install bpy in a Python 3.11 venv and set "
                    "SNOWSIM_BLENDER to its python)")
    cmd = [exe] if which == "bpy" else [exe, "-b", "--factory-startup", "--python"]
    script = tmp_path / "bl.py"
    script.write_text(BLENDER)
    k = 3
    ply = run / "export" / "ply" / f"surface_{k:05d}.ply"
    args = [str(run / "export" / "run.usdc"), str(ply), str(k)]
    got = _report([*cmd, str(script), *(["--", *args] if len(cmd) > 1 else args)])
    head = ply.read_bytes().split(b"end_header")[0].decode()
    n_vertices = int(next(line.split()[2] for line in head.splitlines() if line.startswith("element vertex")))
    n_faces = int(next(line.split()[2] for line in head.splitlines() if line.startswith("element face")))
    assert got["ply_vertices"] <= n_vertices and got["ply_faces"] == n_faces  # Blender merges nothing but
    assert got["ply_vertices"] > 0.9 * n_vertices                             # unused vertices
    if "frames" not in got:
        pytest.skip(f"this Blender {got['version']} has no USD importer (Debian builds it without)")
    fr = frames(run)
    assert got["frames"] == [0, len(fr) - 1]
    np.testing.assert_allclose(got["box"], fr[k]["body_position"][0], atol=1e-5)
    assert got["snow_points"] == int((fr[k]["body"] < 0).sum())

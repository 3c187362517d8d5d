"""`snowsim export`: VTK, PLY and USD read back by independent readers (meshio, Pixar's pxr) equal
to the frames; the bodies' meshes placed where their particles are; the snow surface of a
lattice block against its box.
"""

import contextlib
import io
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import tomli_w
from helpers import BASE, deep_merge
from helpers import read_frames as frames

from snowsim.cli import main

meshio = pytest.importorskip("meshio")
pxr = pytest.importorskip("pxr")
pytest.importorskip("pysplashsurf")

BODY = {"name": "hot box", "shape": "box", "size": [0.04, 0.04, 0.04], "position": [0.1, 0.1, 0.13],
        "rotation": [10.0, 20.0, 30.0], "temperature": 40.0, "angular_velocity": [0.0, 0.0, 3.0]}


def _cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A box falling onto the snow block, spinning: 5 frames, the last at 0.11 s (not a multiple of 1/fps)."""
    d = tmp_path_factory.mktemp("export")
    p = d / "scene.toml"
    p.write_text(tomli_w.dumps(deep_merge(BASE, {"simulation": {"duration": 0.11, "fps": 40}, "bodies": [BODY]})))
    code, _, err = _cli(["run", str(p), "--out", str(d / "run"), "--quiet"])
    assert code == 0, err
    code, out, err = _cli(["export", str(d / "run"), "--format", "vtk,ply,usd", "--surface", "--quiet"])
    assert code == 0, err
    assert "6 frames" in out
    return d / "run"


def test_vtu_particles_equal_the_frames(run):
    fr = frames(run)
    assert len(fr) == 6
    for k, f in enumerate(fr):
        m = meshio.read(run / "export" / "vtk" / f"particles_{k:05d}.vtu")
        np.testing.assert_array_equal(m.points, f["x"])
        for key in ("v", "rho", "p", "T", "material", "body"):
            np.testing.assert_array_equal(m.point_data[key], f[key], err_msg=key)
        np.testing.assert_array_equal(m.point_data["id"], np.arange(len(f["x"])))
        assert m.cells[0].type == "vertex" and len(m.cells[0].data) == len(f["x"])


def test_pvd_lists_every_piece_at_the_frame_times(run):
    fr = frames(run)
    root = ET.parse(run / "export" / "run.pvd").getroot()
    sets = root.findall("./Collection/DataSet")
    times = sorted({float(s.get("timestep")) for s in sets})
    np.testing.assert_array_equal(times, [float(f["time"]) for f in fr])
    assert times[-1] == pytest.approx(0.11)  # the end state, not only the multiples of 1/fps
    parts = {s.get("file").split("/")[1].rsplit("_", 1)[0]: s.get("part") for s in sets}
    assert parts == {"particles": "0", "body_hot_box": "1", "surface": "2"}
    for s in sets:
        assert (run / "export" / s.get("file")).is_file()


def _inside_box(points, corners):
    """Whether each point lies inside the (rotated) box spanned by its 8 mesh corners."""
    c = corners.mean(0)
    axes = []
    for a in corners[1:] - corners[0]:  # the three edges from a corner are the box's axes
        if len(axes) < 3 and all(abs(np.dot(a, b)) < 1e-9 * np.dot(a, a) for b in axes) and np.dot(a, a) > 0:
            axes.append(a)
    assert len(axes) == 3
    rel = points - c
    return np.all([np.abs(rel @ (a / np.linalg.norm(a))) <= np.linalg.norm(a) / 2 + 1e-6 for a in axes], axis=0)


def test_body_mesh_covers_its_particles_in_every_frame(run):
    """The box mesh placed by the frame's centre and quaternion (as ParaView gets it) encloses all
    the body's particles (spinning at 3 rad/s and tilted), and its centre is theirs."""
    for k, f in enumerate(frames(run)):
        m = meshio.read(run / "export" / "vtk" / f"body_hot_box_{k:05d}.vtu")
        assert len(m.points) == 8 and m.cells[0].type == "triangle" and len(m.cells[0].data) == 12
        pts = f["x"][f["body"] == 0].astype(np.float64)
        assert _inside_box(pts, m.points).all()
        np.testing.assert_allclose(m.points.mean(0), pts.mean(0), atol=1e-6)
        np.testing.assert_allclose(m.point_data["T"], f["T"][f["body"] == 0].mean(), rtol=1e-6)


def test_ply_reads_back(run):
    fr = frames(run)
    k = 3
    m = meshio.read(run / "export" / "ply" / f"particles_{k:05d}.ply")
    np.testing.assert_array_equal(m.points, fr[k]["x"])
    np.testing.assert_array_equal(np.stack([m.point_data[f"v_{c}"] for c in "xyz"], 1), fr[k]["v"])
    np.testing.assert_array_equal(m.point_data["T"], fr[k]["T"])
    np.testing.assert_array_equal(m.point_data["id"], np.arange(len(fr[k]["x"])))
    head = (run / "export" / "ply" / f"particles_{k:05d}.ply").read_bytes().split(b"end_header")[0].decode()
    assert "element face" not in head  # a point cloud: no one-vertex faces
    types = {line.split()[1] for line in head.splitlines() if line.startswith("property ") and "list" not in line}
    assert types <= {"float", "double", "int", "uchar", "char", "short", "ushort", "uint"}, types  # PLY's own names
    s = meshio.read(run / "export" / "ply" / f"surface_{k:05d}.ply")
    assert len(s.cells[0].data) > 100 and {"nx", "ny", "nz", "T"} <= set(s.point_data)
    n = np.stack([s.point_data[c] for c in ("nx", "ny", "nz")], 1)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-3)


def test_usd_time_samples_equal_the_frames(run):
    from pxr import Usd, UsdGeom

    fr = frames(run)
    cfg = json.loads((run / "summary.json").read_text())
    stage = Usd.Stage.Open(str(run / "export" / "run.usdc"))
    fps = 40.0
    assert stage.GetTimeCodesPerSecond() == fps and UsdGeom.GetStageUpAxis(stage) == "Z"
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    snow = UsdGeom.Points(stage.GetPrimAtPath("/World/Snow"))
    codes = snow.GetPointsAttr().GetTimeSamples()
    np.testing.assert_allclose(codes, [float(f["time"]) * fps for f in fr])
    assert stage.GetEndTimeCode() == pytest.approx(0.11 * fps)
    xf = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Bodies/hot_box"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Bodies/hot_box/hot_box"))
    local = np.array(mesh.GetPointsAttr().Get())
    for f, tc in zip(fr, codes, strict=True):
        is_snow = f["body"] < 0
        np.testing.assert_array_equal(np.array(snow.GetPointsAttr().Get(tc)), f["x"][is_snow])
        np.testing.assert_array_equal(np.array(snow.GetVelocitiesAttr().Get(tc)), f["v"][is_snow])
        temp = UsdGeom.PrimvarsAPI(snow).GetPrimvar("temperature").Get(tc)
        np.testing.assert_array_equal(np.array(temp), f["T"][is_snow])
        # USD's own transform maths (row vectors: p' = p M) places the body-frame mesh on its particles
        M = np.array(xf.ComputeLocalToWorldTransform(tc))
        world = local @ M[:3, :3] + M[3, :3]
        np.testing.assert_allclose(M[3, :3], f["body_position"][0], atol=1e-12)
        assert _inside_box(f["x"][f["body"] == 0].astype(np.float64), world).all()
        surf = UsdGeom.Mesh(stage.GetPrimAtPath("/World/SnowSurface"))
        assert len(surf.GetFaceVertexCountsAttr().Get(tc)) > 100
    assert cfg["frames"] == len(fr)


def test_surface_of_a_lattice_block():
    """A 12^3 block at spacing s: a closed surface enclosing the block's box, (12 s)^3, within 6 %
    (its edges and corners are rounded over about a spacing: the deficit falls as the
    marching-cubes cell shrinks), bounds within s/4 of the box, and a linear temperature field
    interpolated to the vertices within one spacing's worth of its gradient."""
    import trimesh

    from snowsim.export.surface_splashsurf import SurfaceParams, reconstruct

    s, n = 0.01, 12
    g = (np.arange(n) + 0.5) * s
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    T = -10.0 + 100.0 * x[:, 2]
    deficits = []
    for cube in (1.0, 0.75, 0.5):
        surf = reconstruct(x, T, s, 400.0, SurfaceParams(cube_size=cube))
        m = trimesh.Trimesh(surf.vertices.astype(np.float64), surf.faces, process=False)
        assert m.is_watertight
        deficits.append(1 - m.volume / (n * s) ** 3)
        np.testing.assert_allclose(surf.vertices.min(0), 0.0, atol=s / 4)
        np.testing.assert_allclose(surf.vertices.max(0), n * s, atol=s / 4)
        assert np.abs(surf.T - (-10.0 + 100.0 * surf.vertices[:, 2])).max() <= 100.0 * s
        outward = ((surf.vertices - surf.vertices.mean(0)) * surf.normals).sum(1) > 0
        assert outward.mean() > 0.99
    assert 0 < deficits[2] < deficits[1] < deficits[0] and deficits[1] < 0.06, deficits


def test_surface_of_a_larger_block_at_the_defaults():
    """A 24^3 block with the default settings: closed, enclosing its box within 5 % (the rounded
    edges' share falls as 1/n: 5.3 % at 12^3, 1.7 % at 24^3)."""
    import trimesh

    from snowsim.export.surface_splashsurf import reconstruct

    s, n = 0.01, 24
    g = (np.arange(n) + 0.5) * s
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    surf = reconstruct(x, np.zeros(len(x), np.float32), s, 400.0)
    m = trimesh.Trimesh(surf.vertices.astype(np.float64), surf.faces, process=False)
    assert m.is_watertight
    assert abs(1 - m.volume / (n * s) ** 3) < 0.05


def test_small_blobs_are_dropped():
    """A lone grain beside the block yields a blob of few triangles that min_triangles removes."""
    from snowsim.export.surface_splashsurf import SurfaceParams, reconstruct

    s = 0.01
    g = (np.arange(8) + 0.5) * s
    block = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x = np.vstack([block, [[0.3, 0.3, 0.3]]])
    T = np.zeros(len(x))
    kept = reconstruct(x, T, s, 400.0, SurfaceParams(min_triangles=200))
    assert kept.vertices[:, 0].max() < 0.1  # the grain at 0.3 m is gone
    every = reconstruct(x, T, s, 400.0, SurfaceParams(min_triangles=0, iso_threshold=0.05))
    assert every.vertices[:, 0].max() > 0.25  # at a low iso level the lone grain has a surface of its own


def test_frame_selection_and_formats(run, tmp_path):
    import shutil

    r = tmp_path / "run"
    shutil.copytree(run, r, ignore=shutil.ignore_patterns("export"))
    code, out, err = _cli(["export", str(r), "--format", "ply", "--frames", "2:3", "--quiet"])
    assert code == 0, err
    assert sorted(p.name for p in (r / "export" / "ply").iterdir()) == [
        "body_hot_box_00002.ply", "body_hot_box_00003.ply", "particles_00002.ply", "particles_00003.ply"]
    assert not (r / "export" / "run.usdc").exists() and not (r / "export" / "vtk").exists()


@pytest.mark.parametrize("args, words", [
    (["--format", "obj"], ["unknown format 'obj'", "vtk, ply, usd"]),
    (["--frames", "3:9"], ["frames 0..5"]),
    (["--frames", "a:b"], ["must be A:B"]),
    (["--surface", "--surface-option", "cube_size=0"], ["cube_size out of range"]),
    (["--surface", "--surface-option", "colour=red"], ["unknown surface option 'colour'"]),
    (["--surface-option", "cube_size"], ["KEY=VALUE"]),
])
def test_bad_export_arguments(run, args, words):
    code, _, err = _cli(["export", str(run), "--quiet", *args])
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    for w in words:
        assert w in err, err


def test_export_of_a_folder_without_frames_or_with_a_truncated_frame(run, tmp_path):
    import shutil

    code, _, err = _cli(["export", str(tmp_path), "--quiet"])
    assert code == 2 and "no frames" in err
    r = tmp_path / "run"
    shutil.copytree(run, r, ignore=shutil.ignore_patterns("export"))
    f = r / "frames" / "frame_00002.npz"
    f.write_bytes(f.read_bytes()[:300])
    code, _, err = _cli(["export", str(r), "--quiet", "--format", "vtk"])
    assert code == 2 and "frame_00002.npz" in err and "truncated" in err and err.count("\n") == 1


def _blender_or_skip():
    from snowsim.render import RenderError
    from snowsim.render_blender import find_blender

    try:
        return find_blender()
    except RenderError:
        pytest.skip("no Blender here (apt install blender, or pip install bpy and set SNOWSIM_BLENDER)")


def test_blender_render_shows_the_snow_and_the_hot_box(run, tmp_path):
    """Rendered by the real Blender: the white snow fills a good part of the picture, and with the
    temperature colours the 40 °C box is red where the -5 °C snow is blue."""
    import shutil

    import imageio.v3 as iio

    from snowsim.render_blender import render_blender

    _blender_or_skip()
    r = tmp_path / "run"
    shutil.copytree(run, r, ignore=shutil.ignore_patterns("export"))
    for colour in ("snow", "temperature"):
        w = render_blender(r, every=5, colour=colour, samples=4, width=320, height=240, progress=False, video=False)
        assert len(w["frames"]) == 2
        img = iio.imread(w["frames"][1])[..., :3].astype(int)
        assert img.shape == (240, 320, 3) and img.std() > 10
        if colour == "snow":
            white = (img.min(-1) > 170) & (np.ptp(img, -1) < 30)
            assert white.mean() > 0.05, white.mean()
        else:
            red = (img[..., 0] > 150) & (img[..., 1] < 90) & (img[..., 2] < 90)
            blue = (img[..., 2] > 150) & (img[..., 0] < 90)
            assert red.mean() > 0.002 and blue.mean() > 0.05, (red.mean(), blue.mean())


def test_render_auto_falls_back_to_matplotlib_without_blender(run, tmp_path, monkeypatch):
    import shutil

    import snowsim.render_blender as rb
    from snowsim.render import RenderError

    def missing(explicit=None):
        raise RenderError("--engine blender: Blender not found")

    monkeypatch.setattr(rb, "find_blender", missing)
    r = tmp_path / "run"
    shutil.copytree(run, r, ignore=shutil.ignore_patterns("export"))
    code, out, err = _cli(["render", str(r), "--no-video", "--every", "5"])
    assert code == 0, err
    assert "rendering the particles with matplotlib" in err and "(matplotlib)" in out
    code, _, err = _cli(["render", str(r), "--no-video", "--engine", "blender", "--quiet"])
    assert code == 2 and "Blender not found" in err and err.count("\n") == 1


def test_run_with_export_equals_an_export_afterwards(run, tmp_path):
    """`snowsim run --export vtk,ply,usd --surface` (the frames handed to a background exporter as
    they are written) gives the same files' contents as `snowsim export` of the finished run."""
    from pxr import Usd, UsdGeom

    p = tmp_path / "scene.toml"
    p.write_text((run / "scene.resolved.toml").read_text())
    live = tmp_path / "live"
    code, _, err = _cli(["run", str(p), "--out", str(live), "--quiet", "--export", "vtk,ply,usd", "--surface"])
    assert code == 0, err
    names = sorted(q.name for q in (live / "export" / "vtk").iterdir())
    assert names == sorted(q.name for q in (run / "export" / "vtk").iterdir())
    for name in names:
        a, b = meshio.read(live / "export" / "vtk" / name), meshio.read(run / "export" / "vtk" / name)
        if name.startswith("surface"):
            # splashsurf's vertex order and the last bits of its float32 sums depend on how its threads
            # split the work (the background exporter runs at idle priority): match each vertex to the
            # nearest of the other surface, then compare to float32 rounding
            from scipy.spatial import cKDTree

            assert len(a.points) == len(b.points) and len(a.cells[0].data) == len(b.cells[0].data), name
            d, j = cKDTree(b.points).query(a.points)
            assert d.max() < 1e-5 and len(set(j)) == len(j), name
            for key in b.point_data:
                np.testing.assert_allclose(a.point_data[key], b.point_data[key][j], atol=1e-4, err_msg=name)
            continue
        np.testing.assert_array_equal(a.points, b.points, err_msg=name)
        for key in b.point_data:
            np.testing.assert_array_equal(a.point_data[key], b.point_data[key], err_msg=f"{name} {key}")
    assert ET.parse(live / "export" / "run.pvd").getroot().findall("./Collection/DataSet") != []
    sa, sb = (Usd.Stage.Open(str(d / "export" / "run.usdc")) for d in (live, run))
    pa, pb = (UsdGeom.Points(s.GetPrimAtPath("/World/Snow")).GetPointsAttr() for s in (sa, sb))
    assert pa.GetTimeSamples() == pb.GetTimeSamples()
    for tc in pb.GetTimeSamples():
        np.testing.assert_array_equal(np.array(pa.Get(tc)), np.array(pb.Get(tc)))


def test_follow_after_a_resume_exports_the_earlier_frames_too(run, tmp_path):
    """The exporter of a resumed run is first handed frame 3: it exports 0-2 from disk first."""
    import shutil

    from snowsim.export import follow_run

    r = tmp_path / "run"
    shutil.copytree(run, r, ignore=shutil.ignore_patterns("export"))
    done = follow_run(r, ["vtk"], numbers=["3\n", "4\n", "5\n"])
    assert done["frames"] == 6
    assert len(ET.parse(r / "export" / "run.pvd").getroot().findall("./Collection/DataSet")) == 6 * 2


def test_run_export_bad_arguments(tmp_path):
    p = tmp_path / "scene.toml"
    p.write_text(tomli_w.dumps(BASE))
    code, _, err = _cli(["run", str(p), "--out", str(tmp_path / "o"), "--quiet", "--export", "fbx"])
    assert code == 2 and "--export: unknown format 'fbx'" in err
    code, _, err = _cli(["run", str(p), "--out", str(tmp_path / "o"), "--quiet", "--surface"])
    assert code == 2 and "--surface goes with --export" in err
    assert not (tmp_path / "o").exists()


def test_surface_settings_from_the_scene_and_the_command_line():
    """A scene's [surface] table sets the reconstruction; --surface-option goes over it."""
    from snowsim import load_scene
    from snowsim.export import ExportError, surface_params

    cfg = load_scene("stomp", {"surface": {"cube_size": 0.5, "min_triangles": 5}}).config
    p = surface_params(cfg, {"iso_threshold": "0.5"})
    assert (p.cube_size, p.min_triangles, p.iso_threshold, p.smoothing_length) == (0.5, 5, 0.5, 2.0)
    assert surface_params({}, None).cube_size == 1.0  # a run written before [surface] existed: the defaults
    with pytest.raises(ExportError, match="iso_threshold out of range"):
        surface_params(cfg, {"iso_threshold": "1.5"})


def test_failed_export_leaves_nothing_partial(run, tmp_path):
    """A corrupt frame in the middle: exit 2 naming it; export/ as it was (here: absent), no
    export.partial/ left."""
    import shutil

    r = tmp_path / "run"
    shutil.copytree(run, r, ignore=shutil.ignore_patterns("export"))
    (r / "frames" / "frame_00004.npz").write_bytes(b"PK\x03\x04 not a zip")
    code, _, err = _cli(["export", str(r), "--quiet"])
    assert code == 2 and "frame_00004.npz" in err
    assert not (r / "export").exists() and not (r / "export.partial").exists()

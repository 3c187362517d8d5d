"""Mesh bodies: voxelisation counts, file formats, path resolution, the shipped shoe, clean errors."""

import math

import numpy as np
import pytest
import trimesh

import snowsim
from snowsim.cli import main
from snowsim.meshes import data_path, load_mesh, voxelise, winding_numbers
from snowsim.scene import SceneError, body_points, load_scene


def cube_file(tmp_path, ext, side=1.0, name="cube"):
    path = tmp_path / f"{name}.{ext}"
    trimesh.creation.box(extents=(side, side, side)).export(path)
    return path


def mesh_scene(tmp_path, body: dict, spacing=0.01, domain=0.4):
    """A scene file in tmp_path with one mesh body above a small snow slab."""
    import tomli_w

    cfg = {
        "domain": {"min": [0.0, 0.0, 0.0], "max": [domain, domain, domain]},
        "snow": {"spacing": spacing},
        "regions": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [domain, domain, 0.04]}],
        "bodies": [{"shape": "mesh", "position": [domain / 2] * 3, **body}],
    }
    path = tmp_path / "scene.toml"
    path.write_text(tomli_w.dumps(cfg))
    return path


@pytest.mark.parametrize("s", [0.1, 0.125, 0.2, 1 / 12])
def test_unit_cube_gives_one_over_s_cubed(s):
    """A unit cube at spacing s holds (1/s)^3 lattice cells; allowed: one layer more or less per side."""
    box = trimesh.creation.box(extents=(1, 1, 1))
    n = round(1 / s)
    count = len(voxelise(box.vertices, box.faces, s))
    assert (n - 1) ** 3 <= count <= (n + 1) ** 3
    assert count == n**3  # cell centres sit s/2 inside the faces: exact here


def test_shell_is_one_layer():
    """fill = 'shell' keeps n^3 - (n - 2)^3 points of an n^3 cube."""
    box = trimesh.creation.box(extents=(1, 1, 1))
    pts = voxelise(box.vertices, box.faces, 0.1, fill="shell")
    assert len(pts) == 10**3 - 8**3
    assert np.all(np.abs(pts).max(1) > 0.35)  # every kept point is in the outermost layer (|c| = 0.45)


def test_sphere_volume_converges():
    """Voxelised volume N s^3 -> the mesh's own volume (an icosphere of r = 0.5, 1,280 faces: 0.9 %
    below 4/3 pi r^3); the error shrinks with s (surface error ~ s / r): measured 6.3, 1.7, 0.04 %."""
    sph = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    exact = sph.volume
    assert abs(exact / (4 / 3 * math.pi * 0.5**3) - 1) < 0.01
    errs = [abs(len(voxelise(sph.vertices, sph.faces, s)) * s**3 - exact) / exact for s in (0.1, 0.05, 0.025)]
    assert errs[-1] < 0.01 and errs[2] < errs[1] < errs[0]


def test_winding_number_inside_outside():
    """w = 1 inside a closed surface, 0 outside (solid-angle sum, Van Oosterom & Strackee)."""
    box = trimesh.creation.box(extents=(2, 2, 2))
    tri = np.ascontiguousarray(box.vertices[box.faces])
    w = winding_numbers(np.array([[0.0, 0, 0], [0.9, -0.9, 0.5], [1.5, 0, 0], [0, 0, -3.0]]), tri)
    assert np.allclose(w, [1, 1, 0, 0], atol=1e-9)


def test_inward_facing_mesh_is_flipped(tmp_path):
    box = trimesh.creation.box(extents=(1, 1, 1))
    box.faces = box.faces[:, ::-1]
    path = tmp_path / "inverted.obj"
    box.export(path)
    v, f = load_mesh(path)
    assert len(voxelise(v, f, 0.25)) == 64


@pytest.mark.parametrize("ext", ["obj", "stl", "ply", "glb", "off"])
def test_every_format_through_a_scene(tmp_path, ext):
    """A 10 cm cube in each file type, path relative to the scene file, gives 10^3 particles at 1 cm."""
    cube_file(tmp_path, ext, side=0.1)
    scene = load_scene(mesh_scene(tmp_path, {"mesh": f"cube.{ext}"}))
    b = scene.config["bodies"][0]
    assert b["mesh"] == str((tmp_path / f"cube.{ext}").resolve())  # resolved scene holds the absolute path
    assert len(body_points(b, 0.01)) == 1000


def test_scale_rotation_position(tmp_path):
    """A cube in millimetres scaled by 1e-3, rotated 90 degrees and placed: particles where asked."""
    cube_file(tmp_path, "stl", side=60.0, name="mm")
    path = mesh_scene(tmp_path, {"mesh": "mm.stl", "scale": [1e-3, 1e-3, 2e-3], "rotation": [90.0, 0.0, 0.0],
                                 "position": [0.2, 0.2, 0.25]})
    sim = snowsim.Simulation(load_scene(path))
    x = sim.state.by_id("x")[sim.state.by_id("body") >= 0]
    assert len(x) == 6 * 6 * 12
    ext = x.max(0) - x.min(0)  # a 6 x 6 x 12 cm box turned about x: 6 cm along x, 12 along y, 6 along z
    assert np.allclose(ext, [0.05, 0.11, 0.05], atol=1e-6)
    assert np.allclose(x.mean(0), [0.2, 0.2, 0.25], atol=1e-6)


def test_relative_path_is_relative_to_the_scene_not_the_cwd(tmp_path, monkeypatch):
    (tmp_path / "meshes").mkdir()
    cube_file(tmp_path / "meshes", "obj", side=0.05)
    path = mesh_scene(tmp_path, {"mesh": "meshes/cube.obj"})
    monkeypatch.chdir("/")
    assert load_scene(path).particle_count() > 125


def test_shipped_shoe():
    """The shoe voxelises to 287 +- 30 particles at the default spacing, heel lower than the toe's tread,
    the collar at the back, and it is a closed mesh."""
    cfg = {"shape": "mesh", "mesh": "snowsim:shoe.obj", "scale": [1.0, 1.0, 1.0], "fill": "solid"}
    pts = body_points(cfg, 0.01)
    assert 257 <= len(pts) <= 317
    load_mesh(data_path("shoe.obj"))  # watertight, readable
    fine = body_points(cfg, 0.004)  # the shape's features are finer than the 1 cm lattice
    x, z = fine[:, 0], fine[:, 2]
    length = np.ptp(x)
    assert 0.12 < length < 0.2
    heel = x < x.min() + 0.2 * length
    toe = x > x.max() - 0.2 * length
    assert z[heel].min() < z[toe].min()  # the heel reaches lower than the toe
    assert z[heel].max() > z[toe].max()  # the collar rises at the back


@pytest.mark.parametrize("make, message", [
    (lambda d: None, "not found"),
    (lambda d: (d / "m.stl").write_bytes(b"\x00garbage" * 5), "too short for a binary STL"),
    (lambda d: (d / "m.stl").write_bytes(bytes(80) + (3).to_bytes(4, "little") + bytes(100)), "declares 3 triangles"),
    (lambda d: (d / "m.stl").write_bytes(b"solid x\nfacet \xff\xfe garbage\n" * 3), "not ASCII STL text"),
    (lambda d: (d / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\n"),
     "not watertight"),
    (lambda d: (d / "m.obj").write_text("# nothing\n"), "no triangles"),
    (lambda d: (d / "m.txt").write_text("hello"), "unsupported mesh type"),
])
def test_bad_mesh_gives_clean_error(tmp_path, make, message):
    make(tmp_path)
    name = next((p.name for p in tmp_path.iterdir() if p.name.startswith("m.")), "m.obj")
    path = mesh_scene(tmp_path, {"mesh": name})
    with pytest.raises(SceneError) as e:
        load_scene(path)
    assert e.value.field == "bodies[0].mesh" and message in e.value.message
    assert str(path) in str(e.value)


def test_bad_mesh_exit_code_2(tmp_path, capsys):
    path = mesh_scene(tmp_path, {"mesh": "missing.obj"})
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "bodies[0].mesh" in err and "not found" in err and "Traceback" not in err


def test_mesh_key_rules(tmp_path):
    with pytest.raises(SceneError, match="required with shape = 'mesh'"):
        load_scene(mesh_scene(tmp_path, {}))
    path = mesh_scene(tmp_path, {"shape": "box", "mesh": "cube.obj"})
    with pytest.raises(SceneError, match="only used with shape = 'mesh'"):
        load_scene(path)


def test_mesh_in_wrong_units_is_caught(tmp_path):
    """A mesh in millimetres read as metres is far larger than the lattice allows: a clean error."""
    cube_file(tmp_path, "obj", side=500.0, name="big")
    with pytest.raises(SceneError, match="check its units"):
        load_scene(mesh_scene(tmp_path, {"mesh": "big.obj", "position": [0.2, 0.2, 0.2]}))

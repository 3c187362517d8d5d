"""Snow below a height field: noise, .npy and image maps, counts, errors."""

import numpy as np
import pytest
import tomli_w

from snowsim.scene import SceneError, load_scene, region_points
from snowsim.terrain import sample_bilinear, value_noise


def hf_region(**kw):
    r = {"shape": "heightfield", "min": [0.0, 0.0, 0.0], "max": [0.2, 0.1, 0.1], "height_map": "",
         "roughness": 0.3, "wavelength": 0.05, "seed": 0}
    r.update(kw)
    return r


def hf_scene(tmp_path, **region):
    path = tmp_path / "terrain.toml"
    path.write_text(tomli_w.dumps({"domain": {"min": [0, 0, 0], "max": [0.2, 0.1, 0.2]},
                                   "regions": [hf_region(**region)]}))
    return path


def test_noise_is_seeded_and_spans_unit_interval():
    x, y = np.meshgrid(np.linspace(0, 0.3, 40), np.linspace(0, 0.2, 30))
    a = value_noise(x.ravel(), y.ravel(), 0.08, 3)
    assert np.array_equal(a, value_noise(x.ravel(), y.ravel(), 0.08, 3))
    assert not np.allclose(a, value_noise(x.ravel(), y.ravel(), 0.08, 4))
    assert a.min() == pytest.approx(0.0) and a.max() == pytest.approx(1.0)


def test_noise_surface_depth_is_roughness():
    """z_s = max_z - roughness (max_z - min_z) n, n in [0, 1]: zero roughness is the full box,
    and the highest column is full while the lowest is cut by the roughness."""
    full = region_points(hf_region(roughness=0.0), 0.01)
    assert len(full) == 20 * 10 * 10
    pts = region_points(hf_region(roughness=0.5), 0.01)
    cols = {}
    for x, y, _ in np.round(pts / 0.005).astype(int):
        cols[(x, y)] = cols.get((x, y), 0) + 1
    assert max(cols.values()) == 10 and min(cols.values()) == 5 and len(cols) == 200


def test_npy_constant_half(tmp_path):
    np.save(tmp_path / "half.npy", np.full((4, 3), 0.5))
    scene = load_scene(hf_scene(tmp_path, height_map="half.npy"))
    assert scene.particle_count() == 20 * 10 * 5  # surface at z = 0.05: the lattice layers 0.005 .. 0.045


def test_npy_ramp_orientation(tmp_path):
    """a[ix, iy]: the first axis runs along x; a ramp 0 -> 1 in x fills more snow at larger x."""
    a = np.tile(np.linspace(0.0, 1.0, 11)[:, None], (1, 2))
    np.save(tmp_path / "ramp.npy", a)
    scene = load_scene(hf_scene(tmp_path, height_map="ramp.npy"))
    pts = region_points(scene.config["regions"][0], 0.01)
    zs = 0.1 * (pts[:, 0] / 0.2)  # bilinear interpolation of a linear ramp is exact
    assert np.all(pts[:, 2] <= zs + 1e-9)
    assert pts[pts[:, 0] > 0.19, 2].max() == pytest.approx(0.095)
    assert pts[pts[:, 0] < 0.01, 2].size == 0


def test_image_matches_npy(tmp_path):
    iio = pytest.importorskip("imageio.v3")
    a = np.zeros((20, 10))  # a[ix, iy]
    a[:, :5] = 1.0  # the low-y half full height
    img = (a.T[::-1] * 255).astype(np.uint8)  # rows: top = max y
    iio.imwrite(tmp_path / "map.png", img)
    np.save(tmp_path / "map.npy", a)
    n_img = load_scene(hf_scene(tmp_path, height_map="map.png")).particle_count()
    n_npy = load_scene(hf_scene(tmp_path, height_map="map.npy")).particle_count()
    assert n_img == n_npy
    pts = region_points(load_scene(hf_scene(tmp_path, height_map="map.png")).config["regions"][0], 0.01)
    assert pts[:, 1].max() < 0.06  # the snow is on the low-y side


def test_bilinear_is_exact_on_linear_fields():
    a = np.add.outer(np.linspace(0, 1, 5), 2 * np.linspace(0, 1, 7)) / 3
    u, v = np.random.default_rng(0).random((2, 50))
    assert np.allclose(sample_bilinear(a, u, v), (u + 2 * v) / 3)


@pytest.mark.parametrize("content, message", [
    (None, "not found"),
    (np.full((3, 3), 1.5), "values must be fractions"),
    (np.zeros(5), "2-D numeric array"),
    (np.array([[np.nan, 0.0], [0.0, 0.0]]), "non-finite"),
])
def test_bad_height_map(tmp_path, content, message):
    if content is not None:
        np.save(tmp_path / "bad.npy", content)
    with pytest.raises(SceneError) as e:
        load_scene(hf_scene(tmp_path, height_map="bad.npy"))
    assert e.value.field == "regions[0].height_map" and message in e.value.message


def test_height_map_needs_heightfield_shape(tmp_path):
    np.save(tmp_path / "ok.npy", np.zeros((2, 2)))
    with pytest.raises(SceneError, match="only used with shape = 'heightfield'"):
        load_scene(hf_scene(tmp_path, shape="box", height_map="ok.npy"))


def test_stomp_scene_counts():
    """The paper's stomp scene: about 4,096 snow particles below the height field and 287 in the shoe."""
    scene = load_scene("stomp")
    s = scene.config["snow"]["spacing"]
    snow = sum(len(region_points(r, s)) for r in scene.config["regions"])
    assert abs(snow - 4096) <= 0.02 * 4096
    assert abs(scene.particle_count() - snow - 287) <= 30

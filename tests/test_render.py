"""`snowsim render`: colour map, PNG frames, MP4, plot; clean errors."""

import numpy as np
import pytest

from snowsim.cli import main
from snowsim.render import temperature_colours


def test_colour_map_is_the_papers():
    """Blue at the cold end, green in the middle, red at the hot end, linear in between."""
    rgb = temperature_colours([-10.0, 15.0, 40.0, 2.5, -99.0, 99.0], -10.0, 40.0)
    np.testing.assert_allclose(rgb[0], [0, 0, 1])
    np.testing.assert_allclose(rgb[1], [0, 1, 0])
    np.testing.assert_allclose(rgb[2], [1, 0, 0])
    np.testing.assert_allclose(rgb[3], [0, 0.5, 0.5])  # a quarter of the way: half blue, half green
    np.testing.assert_allclose(rgb[4], [0, 0, 1])  # clamped
    np.testing.assert_allclose(rgb[5], [1, 0, 0])


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("r") / "heat"
    assert main(["run", "heat-drop", "--out", str(out), "--duration", "0.06", "--fps", "50", "--quiet"]) == 0
    return out


def test_render_writes_frames_video_and_plot(small_run, capsys):
    assert main(["render", str(small_run), "--quiet", "--engine", "matplotlib"]) == 0
    r = small_run / "render"
    pngs = sorted(r.glob("frame_*.png"))
    assert len(pngs) == 4  # frames 0..3
    assert (r / "movie.mp4").stat().st_size > 1000
    assert (r / "temperature.png").stat().st_size > 1000
    s = np.load(r / "temperature_series.npz")
    assert s["T_object"][0] == pytest.approx(40.0) and s["T_snow"][0] == pytest.approx(-10.0)
    import matplotlib.image as mpimg

    img = mpimg.imread(pngs[-1])
    assert img.shape[0] == 720 and img.shape[1] == 960
    # the picture shows both ends of the colour map: cold blue snow and the hot box
    px = img[..., :3].reshape(-1, 3)
    assert ((px[:, 2] > 0.8) & (px[:, 0] < 0.2)).sum() > 1000  # blue
    assert ((px[:, 0] > 0.6) & (px[:, 2] < 0.2)).sum() > 500  # red


def test_render_of_a_folder_without_frames_fails_cleanly(tmp_path, capsys):
    assert main(["render", str(tmp_path), "--quiet", "--engine", "matplotlib"]) == 2
    err = capsys.readouterr().err
    assert "no frames" in err and "Traceback" not in err


def test_render_by_liquid_fraction(small_run, tmp_path, capsys):
    """--color liquid: a run without melting says why it cannot; the melt scene's water is drawn blue
    (w = 1) beside near-white dry snow (w = 0)."""
    assert main(["render", str(small_run), "--quiet", "--engine", "matplotlib", "--color", "liquid",
                 "--no-video"]) == 2
    assert "melting.enabled = false" in capsys.readouterr().err
    out = tmp_path / "melt"
    assert main(["run", "melt", "--out", str(out), "--duration", "0.4", "--fps", "5", "--quiet"]) == 0
    assert main(["render", str(out), "--quiet", "--engine", "matplotlib", "--color", "liquid", "--no-video"]) == 0
    import matplotlib.image as mpimg

    px = mpimg.imread(sorted((out / "render").glob("frame_*.png"))[-1])[..., :3].reshape(-1, 3)
    assert ((px[:, 2] > 0.7) & (px[:, 0] < 0.2)).sum() > 100  # water blue
    assert ((px[:, 0] > 0.85) & (px[:, 1] > 0.85) & (px[:, 2] > 0.9)).sum() > 1000  # dry snow (and background)

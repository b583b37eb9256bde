"""Rendering: GIF and MP4 writers on synthetic frames, filmstrip layout, cameras.

The writers and the filmstrip need no OpenGL; one test renders a tiny model and
skips where no offscreen context can be made.
"""

import itertools
import sys

import matplotlib.pyplot as plt
import mujoco
import numpy as np
import pytest

from aicsm_jax import render
from aicsm_jax.tasks import scene


def _frames(n: int = 6, h: int = 31, w: int = 47) -> np.ndarray:
    """A white square moving right on grey: (n, h, w, 3) uint8, odd sizes."""
    frames = np.full((n, h, w, 3), 60, np.uint8)
    for i in range(n):
        frames[i, 8:20, 4 + 6 * i : 16 + 6 * i] = 255
    return frames


def test_gif_writer_round_trip(tmp_path):
    from PIL import Image

    frames = _frames()
    path = render.write_video(frames, tmp_path / "a.gif", fps=10)
    with Image.open(path) as im:
        assert im.n_frames == len(frames)
        assert im.size == (47, 31)
        assert im.info["duration"] == 100
        im.seek(3)
        got = np.asarray(im.convert("RGB"))
    np.testing.assert_allclose(got, frames[3], atol=8)


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # the reader's ffmpeg
def test_mp4_writer_round_trip(tmp_path):
    iio = pytest.importorskip("imageio.v3")
    pytest.importorskip("imageio_ffmpeg")
    frames = _frames()
    path = render.write_video(frames, tmp_path / "a.mp4", fps=10)
    assert path.read_bytes()[4:8] == b"ftyp"  # an ISO media (MP4) file
    got = iio.imread(path, plugin="FFMPEG", index=None)
    assert got.shape == (len(frames), 32, 48, 3)  # padded to even sizes
    # Lossy, but the square is where it was in each frame.
    err = np.abs(got[:, :31, :47].astype(int) - frames).mean(axis=(1, 2, 3))
    assert err.max() < 12, err
    meta = iio.immeta(path, plugin="FFMPEG")
    assert meta["fps"] == pytest.approx(10)


def test_mp4_without_the_video_extra_names_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio", None)
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    with pytest.raises(ImportError, match=r"aicsm-jax\[video\]"):
        render.write_mp4(_frames(), tmp_path / "a.mp4", fps=10)
    assert not (tmp_path / "a.mp4").exists()


def test_writers_refuse_bad_input(tmp_path):
    with pytest.raises(ValueError, match="suffix"):
        render.write_video(_frames(), tmp_path / "a.avi", fps=10)
    with pytest.raises(ValueError, match="fps"):
        render.write_gif(_frames(), tmp_path / "a.gif", fps=0)
    with pytest.raises(ValueError, match="uint8"):
        render.write_gif(_frames().astype(float), tmp_path / "a.gif", fps=10)
    with pytest.raises(ValueError, match="frames"):
        render.write_gif(_frames()[:0], tmp_path / "a.gif", fps=10)


def _text_boxes(fig):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    texts = [ax.title for ax in fig.axes if ax.get_title()]
    if fig._suptitle is not None:
        texts.append(fig._suptitle)
    return [t.get_window_extent(renderer) for t in texts], renderer


@pytest.mark.parametrize("n", [3, 8, 12, 14])
def test_filmstrip_titles_do_not_overlap(n):
    title = (
        "basketball, \u03c4 = 240 cm: d = 21.2 cm, R = 0.00, no success, "
        "and a long explanation that is wider than a three-panel figure"
    )
    fig = render.filmstrip_figure(
        _frames(n, 360, 640), np.arange(n) * 0.25, title=title
    )
    boxes, renderer = _text_boxes(fig)
    assert len(boxes) == n + 1
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b), (a, b)
    page = fig.bbox
    for b in boxes:  # nothing cut off at the edges
        assert page.x0 <= b.x0 and b.x1 <= page.x1 and page.y0 <= b.y0
        assert b.y1 <= page.y1
    # Nor does a title cover an image.
    images = [ax.get_window_extent(renderer) for ax in fig.axes if ax.images]
    for b in boxes:
        for im in images:
            assert not b.overlaps(im), (b, im)
    plt.close(fig)


def test_write_filmstrip_follows_the_suffix(tmp_path):
    for suffix, magic in ((".png", b"\x89PNG"), (".pdf", b"%PDF")):
        path = render.write_filmstrip(
            _frames(2), [0.0, 0.5], tmp_path / f"s{suffix}", title="t"
        )
        assert path.read_bytes().startswith(magic)


def test_basketball_camera_sees_the_throw_and_the_ball():
    """The side camera at render_task's 640x360 frames the arm, the farthest
    hoop and the ball's flight, and shows the ball at the hoop >= 12 px wide."""
    model = scene.load_model(
        "basketball_world.xml", "basketball_tool.xml", "ball_holder"
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "side")
    assert cam >= 0
    width, height = 640, 360
    pos, rot = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    focal = 0.5 * height / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)

    def pixel(p):
        x, y, z = rot.T @ (np.asarray(p) - pos)  # camera looks along -z
        assert z < 0
        return 0.5 * width + focal * x / -z, 0.5 * height - focal * y / -z, -z

    # Arm base, its back swing, the hoop and pole at tau = 240 cm, the ball's
    # highest point (about 1.6 m) and the floor below the hoop.
    points = [(0, 0, 0), (-0.6, 0, 1.0), (2.4, 0, 1.35), (2.6, 0, 1.55)]
    points += [(1.2, 0, 1.7), (2.4, 0, 0.0)]
    for p in points:
        u, v, _ = pixel(p)
        assert 0 <= u <= width and 0 <= v <= height, (p, u, v)
    ball = model.geom_size[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ball")]
    _, _, depth = pixel((2.4, 0, 1.35))
    assert 2 * ball[0] * focal / depth >= 12
    assert model.vis.global_.offwidth >= width
    assert model.vis.global_.offheight >= height


def test_render_trajectory_writes_gif_mp4_and_filmstrip(tmp_path):
    model = mujoco.MjModel.from_xml_string(
        """<mujoco><visual><global offwidth="64" offheight="48"/></visual>
        <worldbody><light pos="0 0 2"/>
        <camera name="c" pos="0 -1 0.2" xyaxes="1 0 0 0 0 1"/>
        <body><joint type="slide" axis="1 0 0"/><geom type="box" size=".05 .05 .05"/>
        </body></worldbody></mujoco>"""
    )
    qpos = np.linspace(-0.3, 0.3, 20)[:, None]
    videos = {"gif_path": tmp_path / "a.gif"}
    try:
        import imageio_ffmpeg  # noqa: F401

        videos["video_path"] = tmp_path / "a.mp4"
    except ImportError:
        pass
    try:
        paths = render.render_trajectory(
            model,
            qpos,
            0.05,
            png_path=tmp_path / "a.png",
            n_strip=4,
            fps=10,
            camera="c",
            width=64,
            height=48,
            title="a box",
            **videos,
        )
    except RuntimeError as err:
        pytest.skip(f"no offscreen OpenGL here: {err}")
    from PIL import Image

    with Image.open(paths["gif"]) as im:
        assert im.n_frames == 10  # 20 poses at 20 Hz, shown at 10 fps
    assert paths["png"].read_bytes().startswith(b"\x89PNG")
    if "video_path" in videos:
        assert paths["video"].read_bytes()[4:8] == b"ftyp"
    with pytest.raises(ValueError, match="video_path"):
        render.render_trajectory(model, qpos, 0.05, video_path=tmp_path / "a.webm")


class _BoxTask:
    """The least render_task needs: a model and a pose trajectory."""

    name, units, qpos_dt, n_control, n_params = "box", "cm", 0.05, 20, 1

    def __init__(self):
        self.mj_model = mujoco.MjModel.from_xml_string(
            """<mujoco><visual><global offwidth="64" offheight="48"/></visual>
            <worldbody><light pos="0 0 2"/>
            <camera name="c" pos="0 -1 0.2" xyaxes="1 0 0 0 0 1"/>
            <body><joint type="slide" axis="1 0 0"/>
            <geom type="box" size=".05 .05 .05"/></body></worldbody></mujoco>"""
        )

    def qpos_trajectory(self, theta, tau):
        return np.linspace(-0.3, 0.3, self.n_control)[:, None]


@pytest.mark.parametrize("progress", [True, False])
def test_render_task_says_each_stage_and_counts_the_frames(tmp_path, capsys, progress):
    """The console's render is silent for minutes otherwise (the first rollout
    compiles): with progress, a line per stage and a bar over the frames."""
    try:
        render.render_task(
            _BoxTask(),
            np.zeros(1),
            35.0,
            tmp_path / "b.gif",
            n_frames=3,
            fps=10,
            progress=progress,
        )
    except RuntimeError as err:
        pytest.skip(f"no offscreen OpenGL here: {err}")
    captured = capsys.readouterr()
    assert captured.out == ""
    if not progress:
        assert captured.err == ""
        return
    assert "render: simulating the rollout at tau = 35" in captured.err
    assert "animation" in captured.err and "10/10" in captured.err
    assert "filmstrip" in captured.err and "3/3" in captured.err

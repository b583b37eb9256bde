"""Offscreen rendering of a MuJoCo qpos trajectory: a GIF or MP4 and a filmstrip.

Generic: any MjModel and a (T, nq) sequence of qpos (e.g. from MuJoCo C for one
policy and task parameter), rendered with ``mujoco.Renderer`` from a named
camera or a free camera. GIFs are written with Pillow, MP4 (H.264) with imageio
and the ffmpeg that imageio-ffmpeg ships (the optional extra
``pip install "aicsm-jax[video]"``), filmstrips with matplotlib.

Offscreen OpenGL: headless machines need ``MUJOCO_GL=egl`` (GPU drivers or
Mesa's EGL; it worked on the project's CPU machine without installing anything)
or ``MUJOCO_GL=osmesa`` (``apt-get install libosmesa6``). MuJoCo picks its GL
backend when it is first imported; this module sets ``MUJOCO_GL=egl`` if it is
unset, and if mujoco was imported before with the default (GLFW) on a machine
without a display, it points MuJoCo's renderer at EGL (else OSMesa) before the
first context is made; if that fails too, a ``RuntimeError`` says what to set.
"""

from __future__ import annotations

import os
import sys
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import mujoco
import numpy as np

from aicsm_jax.io import atomic_path, atomic_write
from aicsm_jax.machine import check_fits, rollout_bytes

_BACKENDS = ("egl", "osmesa")


def _select_headless_backend() -> str:
    """Points MuJoCo's renderer at EGL (else OSMesa) if it would use GLFW headless.

    MuJoCo fixes its GL backend when first imported; without ``MUJOCO_GL`` that
    is GLFW, which needs a display. A failed GLFW attempt can leave the process
    unable to start another backend, so the switch happens before any attempt.
    Returns the backend in use.
    """
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # mujoco before the rendering package (3.3 and older)
        from mujoco import gl_context

    current = getattr(gl_context, "GLContext", None)
    module = getattr(current, "__module__", "") or ""
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if current is not None and not module.endswith("glfw"):
        return module.rsplit(".", 1)[-1]
    if not headless and current is not None:
        return "glfw"
    for name in _BACKENDS:
        try:
            backend = __import__(f"mujoco.{name}", fromlist=["GLContext"])
        except Exception:  # noqa: BLE001, S112 - try the next backend
            continue
        gl_context.GLContext = backend.GLContext
        return name
    return "none"


def _renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """Returns a Renderer on an offscreen GL context (see the module docstring)."""
    backend = _select_headless_backend()
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as err:
        raise RuntimeError(
            f"no offscreen OpenGL context (backend {backend!r}: {err}). Set "
            "MUJOCO_GL=egl (GPU or Mesa EGL) or MUJOCO_GL=osmesa (apt-get install "
            "libosmesa6) before mujoco is imported."
        ) from err


def render_frames(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    *,
    camera: str | int | None = None,
    width: int = 480,
    height: int = 360,
    progress: str | None = None,
) -> np.ndarray:
    """Returns (T, height, width, 3) uint8 images of the poses qpos (T, nq).

    Args:
      model: the compiled model the poses belong to.
      qpos: (T, nq) joint positions; each pose goes through mj_forward.
      camera: a camera name or id of the model; None: the default free camera.
      width, height: pixels; at most the model's offscreen buffer
        (``<visual><global offwidth offheight>``).
      progress: a label: a bar over the frames on stderr; None: silent.
    """
    qpos = np.asarray(qpos, float)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must have shape (T, {model.nq}), got {qpos.shape}")
    if not np.all(np.isfinite(qpos)):
        raise ValueError("qpos contains NaN or inf")
    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        raise ValueError(
            f"{width}x{height} exceeds the model's offscreen buffer "
            f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}"
        )
    if (
        isinstance(camera, str)
        and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0
    ):
        raise ValueError(f"the model has no camera named {camera!r}")
    data = mujoco.MjData(model)
    renderer = _renderer(model, width, height)
    frames = np.empty((len(qpos), height, width, 3), np.uint8)
    bar = None
    if progress is not None:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(qpos), desc=progress, unit="frame", file=sys.stderr)
    try:
        for i, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            if camera is None:
                renderer.update_scene(data)
            else:
                renderer.update_scene(data, camera=camera)
            frames[i] = renderer.render()
            if bar is not None:
                bar.update()
    finally:
        renderer.close()
        if bar is not None:
            bar.close()
    return frames


VIDEO_FORMATS = (".gif", ".mp4")


def write_gif(frames: np.ndarray, path: str | Path, fps: float) -> Path:
    """Writes frames (T, H, W, 3) uint8 as a looping animated GIF; returns the path."""
    from PIL import Image

    frames = _check_frames(frames, fps)
    path = Path(path)
    images = [Image.fromarray(f) for f in frames]
    atomic_write(
        path,
        lambda f: images[0].save(
            f,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=round(1000.0 / fps),
            loop=0,
        ),
    )
    return path


def write_mp4(frames: np.ndarray, path: str | Path, fps: float) -> Path:
    """Writes frames (T, H, W, 3) uint8 as an H.264 MP4 at ``fps``; returns the path.

    Odd widths or heights are padded by one edge pixel (H.264 with yuv420p, the
    pixel format every player reads, needs even sizes).

    Raises:
      ImportError: imageio or imageio-ffmpeg is missing (the ``video`` extra).
    """
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401 - the ffmpeg binary imageio calls
    except ImportError as err:
        raise ImportError(
            "writing MP4 needs imageio and imageio-ffmpeg: "
            'pip install "aicsm-jax[video]" (or write a .gif)'
        ) from err
    frames = _check_frames(frames, fps)
    h, w = frames.shape[1:3]
    frames = np.pad(frames, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    path = Path(path)
    with warnings.catch_warnings(), atomic_path(path, ".tmp.mp4") as tmp:
        # imageio starts ffmpeg with subprocess (fork, then exec at once), which
        # JAX's at-fork hook warns about; nothing runs in the child before exec.
        warnings.filterwarnings(
            "ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning
        )
        with imageio.get_writer(
            tmp,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            pixelformat="yuv420p",
            macro_block_size=1,
            ffmpeg_log_level="error",
        ) as writer:
            for f in frames:
                writer.append_data(f)
    return path


def write_video(frames: np.ndarray, path: str | Path, fps: float) -> Path:
    """Writes frames as a GIF or an MP4, by the suffix of ``path``; returns it."""
    suffix = Path(path).suffix.lower()
    if suffix == ".gif":
        return write_gif(frames, path, fps)
    if suffix == ".mp4":
        return write_mp4(frames, path, fps)
    raise ValueError(f"video suffix must be one of {VIDEO_FORMATS}, got {str(path)!r}")


def _check_frames(frames: np.ndarray, fps: float) -> np.ndarray:
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or len(frames) == 0:
        raise ValueError(f"frames must be (T >= 1, H, W, 3), got {frames.shape}")
    if frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8, got {frames.dtype}")
    return frames


def filmstrip_figure(
    frames: np.ndarray,
    times: np.ndarray,
    title: str | None = None,
    n_cols: int | None = None,
):
    """Returns a matplotlib figure of frames (N, H, W, 3) labelled with times (N,) s.

    The layout is matplotlib's constrained layout, which places the panel titles
    and the figure title without overlap; a title wider than the figure is
    wrapped onto several lines.
    """
    import textwrap

    from aicsm_jax.plots import subplots

    frames = np.asarray(frames)
    n = len(frames)
    if n == 0:
        raise ValueError("need at least one frame")
    if len(times) != n:
        raise ValueError(f"need one time per frame, got {len(times)} for {n}")
    if n_cols is None:
        n_cols = n if n <= 6 else (-(-n // 2) if n <= 12 else 6)
    n_rows = -(-n // n_cols)
    h, w = frames.shape[1:3]
    panel_w = 3.2
    fig, axes = subplots(
        n_rows,
        n_cols,
        figsize=(panel_w * n_cols, n_rows * (panel_w * h / w + 0.35) + 0.5),
        squeeze=False,
        layout="constrained",
    )
    for ax in axes.ravel():
        ax.axis("off")
    for ax, f, t in zip(axes.ravel(), frames, times, strict=False):
        ax.imshow(f)
        ax.set_title(f"t = {t:.2f} s", fontsize=9)
    if title:
        # About 0.6 em per character at 10 pt: 1 inch holds about 12 of them.
        width = max(20, int(12 * panel_w * n_cols))
        fig.suptitle(textwrap.fill(title, width), fontsize=10)
    return fig


def write_filmstrip(
    frames: np.ndarray,
    times: np.ndarray,
    path: str | Path,
    title: str | None = None,
    n_cols: int | None = None,
) -> Path:
    """Writes frames (N, H, W, 3) as a grid of panels labelled with times (N,) s.

    The format follows the suffix of ``path`` (.png, .pdf, .svg).
    """
    fig = filmstrip_figure(frames, times, title=title, n_cols=n_cols)
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    atomic_write(path, lambda f: fig.savefig(f, format=fmt, dpi=150))
    return path


def render_trajectory(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    dt: float,
    *,
    gif_path: str | Path | None = None,
    png_path: str | Path | None = None,
    video_path: str | Path | None = None,
    n_strip: int = 12,
    strip_times: np.ndarray | None = None,
    fps: float = 25.0,
    camera: str | int | None = None,
    width: int = 480,
    height: int = 360,
    title: str | None = None,
    progress: bool = False,
) -> dict[str, Path]:
    """Renders a qpos trajectory sampled every dt seconds to a video and a filmstrip.

    Args:
      model: the compiled model.
      qpos: (T, nq) poses at t = k * dt.
      dt: their sampling period, s.
      gif_path: where to write a GIF animation (real time at ``fps``), or None.
      png_path: where to write ``n_strip`` evenly spaced frames, or None (.png,
        .pdf or .svg).
      video_path: where to write the animation as .gif or .mp4, or None.
      n_strip: frames in the filmstrip, evenly spaced over the trajectory.
      strip_times: instead, the times (s) of the filmstrip's frames.
      fps: animation frame rate; poses are subsampled to it.
      camera, width, height: see :func:`render_frames`.
      title: filmstrip title.
      progress: a bar over the frames drawn on stderr.

    Returns:
      {"gif": path, "video": path, "png": path} for what was written.
    """
    qpos = np.asarray(qpos, float)
    if fps <= 0 or dt <= 0:
        raise ValueError(f"fps and dt must be > 0, got fps={fps}, dt={dt}")
    if video_path is not None and Path(video_path).suffix.lower() not in VIDEO_FORMATS:
        raise ValueError(f"video_path must end in one of {VIDEO_FORMATS}: {video_path}")
    out: dict[str, Path] = {}
    if gif_path is not None or video_path is not None:
        step = max(1, round(1.0 / (fps * dt)))
        idx = np.arange(0, len(qpos), step)
        frames = render_frames(
            model,
            qpos[idx],
            camera=camera,
            width=width,
            height=height,
            progress="animation" if progress else None,
        )
        if gif_path is not None:
            out["gif"] = write_gif(frames, gif_path, 1.0 / (step * dt))
        if video_path is not None:
            out["video"] = write_video(frames, video_path, 1.0 / (step * dt))
    if png_path is not None:
        if strip_times is None:
            idx = np.linspace(0, len(qpos) - 1, n_strip)
        else:
            idx = np.asarray(strip_times, float) / dt
        idx = np.unique(np.clip(np.round(idx), 0, len(qpos) - 1).astype(int))
        frames = render_frames(
            model,
            qpos[idx],
            camera=camera,
            width=width,
            height=height,
            progress="filmstrip" if progress else None,
        )
        out["png"] = write_filmstrip(frames, idx * dt, png_path, title=title)
    return out


def render_task(
    task,
    theta: np.ndarray,
    tau: float,
    out: str | Path,
    n_frames: int = 8,
    fps: float = 25.0,
    width: int = 640,
    height: int = 360,
    progress: bool = False,
) -> list[Path]:
    """Renders one rollout of a MuJoCo task to ``out`` and a .png filmstrip beside it.

    ``out`` ending in .mp4 gives an MP4 (the ``video`` extra), in .gif a GIF;
    any other name is refused (ValueError), never changed. The task provides
    ``qpos_trajectory(theta, tau) -> (T, nq)`` (MuJoCo C) and ``c_model(tau)``
    or ``mj_model``; optional attributes ``qpos_dt`` (s between poses, default
    0.01), ``render_camera`` (a camera name; default the model's first camera,
    else the free camera) and ``rollout_c`` (for the filmstrip's title). The
    size is clipped to the model's offscreen buffer. With ``progress``, each
    stage (the rollout, its score, the frames) is said on stderr as it starts,
    the frames with a bar: the first rollout of a process compiles the task's
    plan, which takes a minute or more on a loaded CPU.

    Returns:
      [video path, png path].
    """

    def say(text: str) -> None:
        if progress:
            print(f"render: {text}", file=sys.stderr, flush=True)

    video = _video_path(out)
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    model = task.c_model(tau) if hasattr(task, "c_model") else task.mj_model
    dt = float(getattr(task, "qpos_dt", 0.01))
    width = min(width, model.vis.global_.offwidth)
    height = min(height, model.vis.global_.offheight)
    _check_render_fits(task, n_frames, max(1, round(1.0 / (fps * dt))), width * height)
    say(f"simulating the rollout at tau = {tau:g} (the first one compiles) ...")
    qpos = task.qpos_trajectory(theta, tau)
    if n_frames > len(qpos):
        raise ValueError(
            f"n_frames (--frames) must be at most the rollout's {len(qpos)} poses, "
            f"got {n_frames}"
        )
    camera = getattr(task, "render_camera", None)
    if camera is None and model.ncam > 0:
        camera = 0  # the world file's camera (both scenes have a "side" view)
    if hasattr(task, "rollout_c"):
        say("scoring it for the filmstrip's title ...")
    paths = render_trajectory(
        model,
        qpos,
        dt,
        video_path=video,
        png_path=video.with_suffix(".png"),
        n_strip=n_frames,
        fps=fps,
        camera=camera,
        width=width,
        height=height,
        title=_title(task, theta, tau),
        progress=progress,
    )
    return [paths["video"], paths["png"]]


def _video_path(out: str | Path) -> Path:
    """``out`` as a Path, used as given: ValueError unless it ends in a format of
    ``VIDEO_FORMATS`` (never renamed)."""
    video = Path(out)
    if video.suffix.lower() not in VIDEO_FORMATS:
        raise ValueError(
            f"the video's file (--out) must end in {' or '.join(VIDEO_FORMATS)}, "
            f"got {str(out)!r} (the filmstrip goes beside it as .png)"
        )
    return video


def _check_render_fits(task, n_frames: int, step: int, pixels: int) -> None:
    """Bounds a render before anything is simulated or drawn: the poses, the
    animation's frames (one in ``step`` poses) and the filmstrip's, each of
    ``pixels`` RGB pixels (``check_fits``: MemoryError with what to change)."""
    image = pixels * 3
    poses = int(getattr(task, "n_control", 0) or 0)
    check_fits(
        rollout_bytes(task, 1)
        + (poses // step + min(n_frames, poses or n_frames)) * image,
        f"rendering {poses} poses and {n_frames} filmstrip frames",
        "use fewer frames (--frames) or a shorter --horizon",
    )


def _title(task, theta, tau: float) -> str:
    """The filmstrip's title: the task, tau and, where the task has
    ``rollout_c``, the rollout's distance, reward and success."""
    title = f"{task.name}, \u03c4 = {tau:g} {getattr(task, 'units', '')}".rstrip()
    if hasattr(task, "rollout_c"):
        r = task.rollout_c(np.asarray(theta)[None], np.array([tau], np.float32))
        title += (
            f": d = {100 * float(r.distance[0]):.1f} cm, "
            f"R = {float(r.reward_exp[0]):.2f}, "
            + ("success" if bool(r.success[0]) else "no success")
        )
    return title

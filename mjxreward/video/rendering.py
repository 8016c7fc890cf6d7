"""Host-side rendering of episodes to MP4/GIF (MuJoCo's renderer, headless).

The GL backend is chosen before MuJoCo's renderer loads: ``MUJOCO_GL`` if the user set it,
else EGL, else OSMesa. When neither works, :class:`RenderingUnavailable` names the system
package to install. Videos are written with mediapy through the ffmpeg binary that the
``imageio-ffmpeg`` wheel ships (nothing to install system-wide); GIFs through imageio.
"""

from __future__ import annotations

import copy
import os
import pathlib
from typing import Sequence

import numpy as np

from mjxreward.evaluation.recording import record_episode as rollout  # noqa: F401  (public here too)

_BACKENDS = ("egl", "osmesa")
_SELECTED: str | None = None
_PACKAGES = {"egl": "libegl1 and libgl1-mesa-dri (Debian)", "osmesa": "libosmesa6 (Debian)"}


class RenderingUnavailable(RuntimeError):
    """No headless OpenGL backend could be started."""


def _try_backend(name: str) -> str | None:
    """Starts a 1x1 offscreen context with ``name``; returns an error text or None."""
    import subprocess
    import sys

    code = (
        "import mujoco\n"
        "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\".1\"/></worldbody></mujoco>')\n"
        "r = mujoco.Renderer(m, 8, 8); r.update_scene(mujoco.MjData(m)); r.render(); r.close()\n"
    )
    env = dict(os.environ, MUJOCO_GL=name, PYOPENGL_PLATFORM=name)
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120)
    if p.returncode == 0:
        return None
    return (p.stderr.strip().splitlines() or ["unknown error"])[-1]


def select_gl_backend() -> str:
    """Sets ``MUJOCO_GL`` to a working headless backend and returns its name.

    A user's own ``MUJOCO_GL`` is respected as is. Otherwise EGL, then OSMesa, are
    probed in a subprocess (a failed GL start can crash the process that tries it).

    Raises:
      RenderingUnavailable: naming each backend's error and the package it needs.
    """
    global _SELECTED
    if _SELECTED:
        return _SELECTED
    if os.environ.get("MUJOCO_GL"):
        _SELECTED = os.environ["MUJOCO_GL"]
        return _SELECTED
    errors = []
    for name in _BACKENDS:
        err = _try_backend(name)
        if err is None:
            os.environ["MUJOCO_GL"] = name
            os.environ.setdefault("PYOPENGL_PLATFORM", name)
            _install_context(name)
            _SELECTED = name
            return name
        errors.append(f"{name}: {err} (needs {_PACKAGES[name]})")
    raise RenderingUnavailable(
        "no headless OpenGL backend works here; install one of the system packages named: "
        + "; ".join(errors)
    )


def _install_context(name: str) -> None:
    """Points MuJoCo's renderer at ``name``'s context class.

    MuJoCo picks its GL context class from ``MUJOCO_GL`` when it is first imported, which
    may have happened before this module chose a backend.
    """
    import importlib

    from mujoco.rendering.classic import gl_context

    module = importlib.import_module(f"mujoco.{name}")
    gl_context.GLContext = module.GLContext


def _add_sphere(scene, pos, radius, rgba):
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]),
                        np.asarray(pos, np.float64), np.eye(3).flatten(),
                        np.asarray(rgba, np.float32))
    scene.ngeom += 1


#: Shadow-map texels per frame pixel along the frame's longer side (rounded up to a power
#: of two). MuJoCo's default map (4,096 texels square) is drawn for every frame; without a
#: GPU (headless EGL) it took half of a 320 x 240 frame's time (57 against 27 ms per frame
#: with the 1,024 map this rule gives; docs/install.md), and at two texels per pixel a
#: shadow's edge is still finer than a pixel.
SHADOW_TEXELS_PER_PIXEL = 2


def shadow_map_size(model_size: int, width: int, height: int) -> int:
    """The shadow map drawn for ``width`` x ``height`` frames: the smallest power of two
    of at least :data:`SHADOW_TEXELS_PER_PIXEL` texels per pixel of the longer side,
    never above the model's own ``vis.quality.shadowsize`` (``model_size``).

    >>> shadow_map_size(4096, 320, 240), shadow_map_size(4096, 480, 360)
    (1024, 1024)
    >>> shadow_map_size(4096, 1920, 1080), shadow_map_size(512, 320, 240)
    (4096, 512)
    """
    need = SHADOW_TEXELS_PER_PIXEL * max(int(width), int(height))
    return int(min(int(model_size), 1 << max(need - 1, 0).bit_length()))


def render_frames(
    model,
    qpos: np.ndarray,
    ee_path: np.ndarray | None = None,
    mocap_pos: np.ndarray | None = None,
    target: Sequence[float] | None = None,
    width: int = 480,
    height: int = 360,
    camera: str | int | None = None,
    trail_every: int = 1,
    obstacle_radii: np.ndarray | None = None,
    obstacle_geoms: Sequence[int] | None = None,
) -> np.ndarray:
    """Renders one frame per row of ``qpos``, with the end-effector trail and target.

    Args:
      model: a ``mujoco.MjModel`` of the scene.
      qpos: (T, nq) joint positions, one per frame.
      ee_path: (T, 3) end-effector positions for the trail (optional).
      mocap_pos: (T, nmocap, 3) mocap body positions per frame (the scenes' target and
        obstacles; optional).
      target: (3,) target drawn as a red sphere (optional; scenes also have a marker).
      width, height: frame size in pixels.
      camera: a camera name or id of the model; default: a free camera looking at the arm.
      trail_every: draw every k-th trail point.
      obstacle_radii: (T, K) per-frame radii of the geoms ``obstacle_geoms``, m (the
        workspace level's episode radii; 0 hides a parked slot). Drawn on a copy of
        ``model``.
      obstacle_geoms: (K,) geom ids the radii belong to.

    Returns:
      (T, height, width, 3) uint8 frames.
    """
    select_gl_backend()
    import mujoco

    qpos = np.asarray(qpos, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must have shape (T, {model.nq}), got {qpos.shape}")
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    shadow = shadow_map_size(model.vis.quality.shadowsize, width, height)
    if obstacle_radii is not None or shadow != model.vis.quality.shadowsize:
        model = copy.copy(model)  # the caller's model keeps its sizes and shadow map
        model.vis.quality.shadowsize = shadow
    if obstacle_radii is not None:
        geoms = np.asarray(obstacle_geoms)
        rgba = model.geom_rgba[geoms].copy()
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height, width)
    cam = mujoco.MjvCamera()
    if camera is None:
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = (0.3, 0.0, 0.35)
        cam.distance, cam.azimuth, cam.elevation = 1.8, 135.0, -25.0
    frames = []
    try:
        for t in range(qpos.shape[0]):
            data.qpos[:] = qpos[t]
            if mocap_pos is not None:
                data.mocap_pos[:] = mocap_pos[t]
            if obstacle_radii is not None:
                r = np.asarray(obstacle_radii[t], np.float64)
                model.geom_size[geoms, 0] = r
                model.geom_rgba[geoms] = np.where((r > 0)[:, None], rgba, 0.0)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam if camera is None else camera)
            if ee_path is not None:
                for p in np.asarray(ee_path)[: t + 1 : trail_every]:
                    _add_sphere(renderer.scene, p, 0.006, (0.1, 0.6, 1.0, 0.9))
            if target is not None:
                _add_sphere(renderer.scene, target, 0.02, (1.0, 0.1, 0.1, 0.8))
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return np.stack(frames)


def write_video(frames: np.ndarray, path: str | os.PathLike, fps: float = 25.0) -> str:
    """Writes frames to ``path``: ``.mp4`` with mediapy + imageio-ffmpeg, ``.gif`` with imageio.

    Returns:
      The path written.
    """
    path = pathlib.Path(path)
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must have shape (T, H, W, 3), got {frames.shape}")
    check_video_args(path, fps=fps)
    if path.suffix == ".gif":
        import imageio.v3 as iio

        iio.imwrite(path, frames, duration=1000.0 / fps, loop=0)
    else:
        import imageio_ffmpeg
        import mediapy

        mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
        mediapy.write_video(path, frames, fps=fps)
    return str(path)


#: The video formats :func:`write_video` writes, by file suffix.
VIDEO_FORMATS = (".gif", ".mp4")


def check_video_args(out, episodes: int = 1, width: int = 480, height: int = 360,
                     fps: float | None = None) -> None:
    """Refuses a bad video request before any episode is rolled out or drawn.

    Raises:
      ValueError: one line naming the bad value and what is allowed.

    >>> check_video_args("clip.avi")
    Traceback (most recent call last):
    ValueError: unknown video format '.avi'; choose one of ['.gif', '.mp4']
    >>> check_video_args("clip.gif", width=0)
    Traceback (most recent call last):
    ValueError: width must be an integer >= 1 (pixels), got 0
    >>> check_video_args("clip.gif", fps=np.float32(12.5))  # NumPy and JAX scalars pass
    >>> check_video_args("clip.mp4", fps="12")
    Traceback (most recent call last):
    ValueError: fps must be a finite number > 0 (frames per second), got '12'
    """
    suffix = pathlib.Path(out).suffix
    if suffix not in VIDEO_FORMATS:
        raise ValueError(f"unknown video format {suffix!r}; choose one of {list(VIDEO_FORMATS)}")
    for name, value, unit in (("episodes", episodes, ""), ("width", width, " (pixels)"),
                              ("height", height, " (pixels)")):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1{unit}, got {value!r}")
    if fps is not None:
        try:  # any real scalar: int, float, a NumPy or JAX scalar
            rate = float(fps)
        except (TypeError, ValueError):
            rate = float("nan")
        # float() reads "12" and True, so a string or a bool is refused by its type
        if isinstance(fps, (bool, str, bytes)) or not np.isfinite(rate) or rate <= 0:
            raise ValueError(f"fps must be a finite number > 0 (frames per second), got {fps!r}")


def render_run(run_dir, out, episodes: int = 1, seed_index: int = 0, width: int = 480,
               height: int = 360, fps: float | None = None, seed: int = 0) -> str:
    """Renders ``episodes`` deterministic evaluation episodes of a trained run to a video.

    Args:
      run_dir: a training run directory (its config and latest checkpoint).
      out: ``.mp4`` or ``.gif`` path.
      episodes: episodes rendered one after the other.
      seed_index: which of the run's seeds.
      width, height: frame size in pixels.
      fps: frames per second (default: real time, 1 / control_dt).
      seed: RNG seed of the episodes' starts.

    Returns:
      The path written.

    Raises:
      FileNotFoundError: ``run_dir`` is not a training run directory.
      ValueError: an ``out`` that is neither ``.mp4`` nor ``.gif``, a count or size below 1,
        a non-positive ``fps`` (all before the run is read), or a scene without a MuJoCo
        model (the toy task).

    >>> render_run("runs/no-such-run", "reach.mp4")
    Traceback (most recent call last):
    FileNotFoundError: runs/no-such-run/config.json not found: is runs/no-such-run a training run directory?
    """
    import jax

    from mjxreward.runner.policy import evaluation_env, load_policy
    from mjxreward.runner.rundir import read_run_config

    check_video_args(out, episodes, width, height, fps)  # before minutes of rendering
    cfg, _ = read_run_config(pathlib.Path(run_dir))
    # The run's env and episode length, as evaluated in training; the env object evaluate
    # plays, so the episodes run in its program.
    env, steps = evaluation_env(cfg)
    if not hasattr(env, "mj_model"):
        raise ValueError(f"scene {cfg.scene!r} has no MuJoCo model to render")
    policy = load_policy(run_dir, seed_index=seed_index)
    frames = [episode_frames(env, rollout(env, policy, k, steps), width, height)
              for k in jax.random.split(jax.random.PRNGKey(seed), episodes)]
    return write_video(np.concatenate(frames), out, fps=fps or 1.0 / env.dt)


def episode_frames(env, episode: dict, width: int = 480, height: int = 360) -> np.ndarray:
    """The frames of one recorded episode up to its end (its first ``done``).

    Args:
      env: the env that played it (an ``ArmEnv``: its MuJoCo model is drawn).
      episode: a record of :func:`mjxreward.evaluation.record_episode` (``qpos``,
        ``ee``, ``mocap_pos``, ``done``; ``userdata`` at the workspace level).
      width, height: frame size in pixels.

    Returns:
      (T, height, width, 3) uint8 frames; write them with :func:`write_video`.
    """
    done = np.asarray(episode["done"]) > 0
    sl = slice(0, (int(np.argmax(done)) if done.any() else len(done) - 1) + 1)
    radii = {}
    if env.layout_mode.name == "workspace":  # per-episode radii, parked slots hidden
        radii = {"obstacle_radii": episode["userdata"][sl, : env.num_obstacles],
                 "obstacle_geoms": env.scene.obstacle_geoms}
    return render_frames(env.mj_model, episode["qpos"][sl], ee_path=episode["ee"][sl],
                         mocap_pos=episode["mocap_pos"][sl], width=width, height=height, **radii)

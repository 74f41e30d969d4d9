"""Offscreen rendering of MuJoCo playback with the reference motion as a translucent ghost.

The ghost is a second copy of the robot's visual geoms posed at the reference ``qpos`` (a second
``MjData`` through ``mj_kinematics``), appended to the scene with ``mjv_addGeoms`` (dynamic
geoms only, so the floor is not doubled) and recoloured with alpha ~0.3; by default it stands
1 m beside the robot (``ghost_offset``), ``(0, 0, 0)`` draws it over the robot.

The OpenGL context is picked here rather than at ``import mujoco``: ``MUJOCO_GL`` if set, else
EGL, then OSMesa, then GLFW (a display), the first that starts. Frames go to mp4 through
imageio/imageio-ffmpeg (the optional ``video`` extra) or, without them or for a ``.gif`` path,
to an animated GIF through Pillow.
"""

from __future__ import annotations

import importlib
import os
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import mujoco
import numpy as np

GHOST_RGBA = (0.35, 0.65, 1.0, 0.3)
BACKENDS = ("egl", "osmesa", "glfw")


class NoGLBackend(RuntimeError):
    """No OpenGL context could be created (no EGL/OSMesa libraries and no display)."""


def gl_context(width: int, height: int):
    """(context, backend name): the first OpenGL backend that starts, made current."""
    wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
    order = [wanted] if wanted in BACKENDS else []
    order += [b for b in BACKENDS if b not in order]
    errors = []
    for name in order:
        try:
            ctx = importlib.import_module(f"mujoco.{name}").GLContext(width, height)
            ctx.make_current()
            return ctx, name
        except Exception as err:  # import errors, missing libraries, no display
            errors.append(f"{name}: {type(err).__name__}: {err}")
    raise NoGLBackend("no OpenGL backend available (" + "; ".join(errors) + "); install EGL "
                      "(apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or OSMesa")


def add_ghost(model: mujoco.MjModel, ghost: mujoco.MjData, scene: mujoco.MjvScene,
              option: mujoco.MjvOption, rgba: Sequence[float] = GHOST_RGBA) -> None:
    """Append ``ghost``'s dynamic geoms to ``scene`` in the colour ``rgba`` (after posing it)."""
    start = scene.ngeom
    mujoco.mjv_addGeoms(model, ghost, option, mujoco.MjvPerturb(),
                        mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
    for i in range(start, scene.ngeom):
        scene.geoms[i].rgba[:] = rgba


def add_marker(scene: mujoco.MjvScene, pos: Sequence[float], radius: float,
               rgba: Sequence[float]) -> None:
    """Append a sphere of ``radius`` at ``pos`` (3,) in colour ``rgba`` to ``scene``."""
    if scene.ngeom >= scene.maxgeom:
        raise ValueError(f"scene full ({scene.maxgeom} geoms): no room for a marker")
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                        np.full(3, radius), np.asarray(pos, np.float64), np.eye(3).reshape(-1),
                        np.asarray(rgba, np.float32))
    scene.ngeom += 1


def pose_ghost(model: mujoco.MjModel, ghost: mujoco.MjData, qpos: np.ndarray,
               offset: Sequence[float]) -> None:
    """Put ``ghost`` at the reference ``qpos`` (nq,) shifted by ``offset`` (3,) m."""
    ghost.qpos[:] = qpos
    ghost.qpos[:3] += np.asarray(offset)
    mujoco.mj_kinematics(model, ghost)


class OffscreenRenderer:
    """``render(data, ghost_qpos) -> (H, W, 3) uint8`` with a camera following the robot.

    ``fast`` turns shadows and floor reflections off (about 10x faster with software GL).
    """

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480,
                 ghost_offset: Sequence[float] = (0.0, 1.0, 0.0), distance: float = 3.6,
                 azimuth: float = 150.0, elevation: float = -15.0, fast: bool = False) -> None:
        self.model, self.width, self.height = model, width, height
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.ctx, self.backend = gl_context(width, height)
        self.scene = mujoco.MjvScene(model, maxgeom=4 * model.ngeom + 100)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth = distance, azimuth
        self.camera.elevation = elevation
        self.mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.mjr)
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self.ghost = mujoco.MjData(model)
        self.ghost_offset = np.asarray(ghost_offset, np.float64)
        self.fast = fast

    def render(self, data: mujoco.MjData, ghost_qpos: np.ndarray | None = None,
               markers: Sequence[tuple[Sequence[float], float, Sequence[float]]] = ()
               ) -> np.ndarray:
        """One frame; ``markers``: (position (3,), radius m, rgba (4,)) spheres drawn too (the
        camera then looks between the robot and the first, unless a ghost is drawn)."""
        self.ctx.make_current()
        lookat = np.array(data.qpos[:3])
        if ghost_qpos is not None:
            lookat = 0.5 * (lookat + ghost_qpos[:3] + self.ghost_offset)
        elif markers:  # frame the robot and the first marker (e.g. a reach target)
            lookat = 0.5 * (lookat + np.asarray(markers[0][0], np.float64))
        self.camera.lookat[:] = lookat
        self.camera.lookat[2] = 0.75
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        if self.fast:
            self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        if ghost_qpos is not None:
            pose_ghost(self.model, self.ghost, ghost_qpos, self.ghost_offset)
            add_ghost(self.model, self.ghost, self.scene, self.option)
        for pos, radius, rgba in markers:
            add_marker(self.scene, pos, radius, rgba)
        mujoco.mjr_render(self.rect, self.scene, self.mjr)
        rgb = np.empty((self.height, self.width, 3), np.uint8)
        mujoco.mjr_readPixels(rgb, None, self.rect, self.mjr)
        return np.flipud(rgb).copy()

    def close(self) -> None:
        self.mjr.free()
        self.ctx.free()


def write_video(frames: Sequence[np.ndarray] | Iterator[np.ndarray], path: str | os.PathLike,
                fps: float) -> Path:
    """Write RGB frames (H, W, 3) to ``path``: mp4 with imageio-ffmpeg, else a GIF (Pillow).

    Returns the path written (``.gif`` instead of the asked suffix when imageio is missing).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = list(frames)
    if path.suffix.lower() != ".gif":
        try:
            import imageio.v2 as imageio

            with imageio.get_writer(path, fps=fps, codec="libx264", quality=7,
                                    macro_block_size=1) as w:
                for f in frames:
                    w.append_data(f)
            return path
        except ImportError:
            gif = path.with_suffix(".gif")
            warnings.warn(f"imageio/imageio-ffmpeg not installed (pip install "
                          f"'ghost_jax[video]'); writing {gif} instead of {path}", stacklevel=2)
            path = gif
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=max(1, round(1000.0 / fps)))
    return path


def frame_steps(num_steps: int, control_dt: float, fps: float) -> list[int]:
    """The control steps (1-based) after which a frame is taken for ``fps`` frames per second.

    ``fps`` at the control rate gives every step; lower rates keep step ``k`` when
    ``floor(k·dt·fps)`` advances, i.e. ``floor(num_steps·dt·fps)`` frames in all.
    """
    fps = min(fps, 1.0 / control_dt)
    ticks = np.floor(np.arange(num_steps + 1) * control_dt * fps + 1e-6)
    return [k for k in range(1, num_steps + 1) if ticks[k] > ticks[k - 1]]


def record(runner, clip: int, path: str | os.PathLike, steps: int | None = None,
           fps: float | None = None, width: int = 640, height: int = 480,
           ghost_offset: Sequence[float] = (0.0, 1.0, 0.0), fast: bool = False,
           on_step=None) -> tuple[Path, int, dict]:
    """Play ``clip`` with ``runner`` (a ``MujocoRunner``) for ``steps`` control steps (default:
    the clip) without stopping at terminations, rendering the robot and its reference ghost.
    ``on_step(runner, result)`` is also called after every step (e.g. ``dance.DanceRecorder``).

    Returns (written path, number of frames, rollout records).
    """
    steps = steps if steps is not None else int(runner.lib.clip_length[clip]) - 1
    fps = float(fps) if fps else 1.0 / runner.pf.control_dt
    keep = set(frame_steps(steps, runner.pf.control_dt, fps))
    renderer = OffscreenRenderer(runner.model, width, height, ghost_offset, fast=fast)
    frames: list[np.ndarray] = []

    def grab(r, _result) -> None:
        if r.steps in keep:
            frames.append(renderer.render(r.data, r.reference_qpos()))
        if on_step is not None:
            on_step(r, _result)

    try:
        records = runner.rollout(clip, max_steps=steps, stop_on_done=False, on_step=grab)
    finally:
        renderer.close()
    written = write_video(frames, path, min(fps, 1.0 / runner.pf.control_dt))
    return written, len(frames), records


def view(runner, clip: int, steps: int | None = None, realtime: bool = True,
         ghost_offset: Sequence[float] = (0.0, 1.0, 0.0)) -> None:
    """Interactive playback in MuJoCo's passive viewer (needs a display); loops the clip
    until the window closes or ``steps`` steps were played."""
    import time

    import mujoco.viewer

    ghost = mujoco.MjData(runner.model)
    runner.reset(clip)
    played = 0
    with mujoco.viewer.launch_passive(runner.model, runner.data) as v:
        while v.is_running() and (steps is None or played < steps):
            t0 = time.perf_counter()
            result = runner.step()
            played += 1
            pose_ghost(runner.model, ghost, runner.reference_qpos(), ghost_offset)
            with v.lock():
                v.user_scn.ngeom = 0
                add_ghost(runner.model, ghost, v.user_scn, v.opt)
            v.sync()
            if result.truncated or result.cause == "termination/nan":
                runner.reset(clip)
            if realtime:
                time.sleep(max(0.0, runner.pf.control_dt - (time.perf_counter() - t0)))


__all__ = ["GHOST_RGBA", "NoGLBackend", "OffscreenRenderer", "add_ghost", "add_marker",
           "frame_steps", "gl_context", "pose_ghost", "record", "view", "write_video"]

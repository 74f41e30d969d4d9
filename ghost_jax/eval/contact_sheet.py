"""Contact sheets: a clip's poses at a fixed interval, rendered into one PNG grid.

Each tile is the robot posed at the clip's frame nearest to ``t = start + k * every`` (no
physics: ``mj_kinematics`` only), seen by ``OffscreenRenderer``'s camera following the root
from a fixed azimuth relative to the clip's first heading (default: front three-quarter view,
so a turn shows as the robot's back coming into view), with the time stamped in the corner.
The sheets are what the motion captions (``ghost_jax/data/captions``) were written from.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from ghost_jax.eval.video import OffscreenRenderer
from ghost_jax.motion.clip import MotionClip
from ghost_jax.robots.spec import RobotSpec

# Camera azimuth (deg) relative to the clip's first heading: 180 looks the robot in the face.
FRONT_THREE_QUARTER = 150.0


class SheetError(ValueError):
    """A contact sheet cannot be made (bad interval, time range or layout)."""


def sheet_times(duration: float, every: float, start_s: float = 0.0,
                end_s: float | None = None) -> np.ndarray:
    """(n,) tile times ``start_s, start_s + every, ...`` up to ``min(end_s, duration)``."""
    if not (math.isfinite(every) and every > 0):
        raise SheetError(f"every must be a positive number of seconds, got {every}")
    end = duration if end_s is None else min(end_s, duration)
    if not (0.0 <= start_s <= end):
        raise SheetError(f"start {start_s} s is outside the clip's [0, {end:.3f}] s")
    n = math.floor((end - start_s) / every + 1e-9) + 1
    return start_s + every * np.arange(n)


def clip_qpos(clip: MotionClip, spec: RobotSpec, model: mujoco.MjModel, t: float) -> np.ndarray:
    """(nq,) the full qpos of ``clip``'s frame nearest to time ``t`` s."""
    i = int(np.clip(round(t * clip.fps), 0, clip.num_frames - 1))
    qpos = np.array(model.qpos0)
    qpos[:3], qpos[3:7] = clip.root_pos[i], clip.root_quat[i]
    qpos[spec.qpos_adr] = clip.joint_pos[i]
    return qpos


def heading_deg(quat_wxyz: np.ndarray) -> float:
    """Yaw (deg) of a root orientation (4,) w, x, y, z."""
    w, x, y, z = quat_wxyz
    return math.degrees(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def render_tiles(clip: MotionClip, spec: RobotSpec, times: Sequence[float], tile: int = 240,
                 azimuth: float = FRONT_THREE_QUARTER, distance: float = 2.3,
                 fast: bool = True) -> list[np.ndarray]:
    """Renders of ``clip`` at ``times`` (s): a list of (tile, tile, 3) uint8 images."""
    model = spec.mj_model()
    data = mujoco.MjData(model)
    renderer = OffscreenRenderer(model, tile, tile, distance=distance, fast=fast)
    renderer.camera.azimuth = heading_deg(clip.root_quat[0]) + azimuth
    try:
        tiles = []
        for t in times:
            data.qpos[:] = clip_qpos(clip, spec, model, float(t))
            mujoco.mj_kinematics(model, data)
            tiles.append(renderer.render(data))
    finally:
        renderer.close()
    return tiles


def grid(tiles: Sequence[np.ndarray], labels: Sequence[str], columns: int = 8,
         title: str = ""):
    """One ``PIL.Image``: ``tiles`` (each (h, w, 3) uint8) row by row, ``columns`` per row,
    each stamped with its label; a title bar on top when ``title`` is given."""
    from PIL import Image, ImageDraw

    if not tiles:
        raise SheetError("no tiles to lay out")
    if columns < 1:
        raise SheetError(f"columns must be at least 1, got {columns}")
    h, w = tiles[0].shape[:2]
    cols = min(columns, len(tiles))
    rows = -(-len(tiles) // cols)
    top = 20 if title else 0
    sheet = Image.new("RGB", (cols * w, rows * h + top), "white")
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((4, 4), title, fill="black")
    for k, (img, label) in enumerate(zip(tiles, labels, strict=True)):
        x, y = (k % cols) * w, (k // cols) * h + top
        sheet.paste(Image.fromarray(img), (x, y))
        draw.rectangle((x, y, x + 7 * len(label) + 6, y + 14), fill="black")
        draw.text((x + 3, y + 1), label, fill="white")
    return sheet


def contact_sheet(clip: MotionClip, spec: RobotSpec, every: float = 0.5, columns: int = 8,
                  tile: int = 240, start_s: float = 0.0, end_s: float | None = None,
                  azimuth: float = FRONT_THREE_QUARTER):
    """A ``PIL.Image`` grid of ``clip`` every ``every`` s over ``[start_s, end_s]``; tiles of
    ``tile`` x ``tile`` px, ``columns`` per row, each stamped with its time."""
    times = sheet_times(clip.duration, every, start_s, end_s)
    tiles = render_tiles(clip, spec, times, tile, azimuth)
    title = f"{clip.name}: {clip.duration:.1f} s, every {every:g} s"
    return grid(tiles, [f"{t:.1f}s" for t in times], columns, title)


__all__ = ["FRONT_THREE_QUARTER", "SheetError", "clip_qpos", "contact_sheet", "grid",
           "heading_deg", "render_tiles", "sheet_times"]

"""Side-by-side frames of a retargeted clip: the robot (the project renderer) and the scaled
source skeleton drawn beside it as user geoms (spheres at the joints, capsules along the bones).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ghost_jax.eval.video import OffscreenRenderer

SKELETON_RGBA = np.array([0.95, 0.55, 0.15, 1.0], np.float32)
JOINT_RADIUS = 0.035
BONE_RADIUS = 0.02


def add_skeleton(scene: mujoco.MjvScene, pos: np.ndarray, parents: np.ndarray,
                 rgba: np.ndarray = SKELETON_RGBA) -> int:
    """Append spheres at ``pos`` (N, 3) and a capsule per bone (child -> parent) to ``scene``.
    Returns the number of geoms added (fewer when the scene is full)."""
    added = 0
    for j, p in enumerate(parents):
        for kind in ("joint", "bone"):
            if scene.ngeom >= scene.maxgeom or (kind == "bone" and p < 0):
                continue
            geom = scene.geoms[scene.ngeom]
            if kind == "joint":
                mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE,
                                    np.full(3, JOINT_RADIUS), pos[j], np.eye(3).reshape(-1), rgba)
            else:
                mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3),
                                    np.zeros(3), np.eye(3).reshape(-1), rgba)
                mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, BONE_RADIUS,
                                     pos[p], pos[j])
            scene.ngeom += 1
            added += 1
    return added


def side_by_side_frames(model: mujoco.MjModel, qpos: np.ndarray, human_pos: np.ndarray,
                        parents: np.ndarray, frames: Sequence[int],
                        offset: Sequence[float] = (0.0, 1.0, 0.0), width: int = 480,
                        height: int = 360, fast: bool = True) -> list[np.ndarray]:
    """(H, W, 3) uint8 images of the robot at ``qpos[t]`` (T, nq) and the skeleton
    ``human_pos[t]`` (T, N, 3, world, m) shifted by ``offset``, for each ``t`` in ``frames``.

    The camera looks at the pair from the front-left (the robot faces +x at rest)."""
    renderer = OffscreenRenderer(model, width, height, distance=2.9, azimuth=200.0,
                                 elevation=-20.0, fast=fast)
    data = mujoco.MjData(model)
    offset = np.asarray(offset, np.float64)
    images = []
    try:
        for t in frames:
            renderer.ctx.make_current()
            data.qpos[:] = qpos[t]
            mujoco.mj_kinematics(model, data)
            skeleton = human_pos[t] + offset
            renderer.camera.lookat[:] = 0.5 * (qpos[t, :3] + skeleton[0])
            renderer.camera.lookat[2] = 0.55
            mujoco.mjv_updateScene(model, data, renderer.option, None, renderer.camera,
                                   mujoco.mjtCatBit.mjCAT_ALL, renderer.scene)
            if fast:
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            add_skeleton(renderer.scene, skeleton, parents)
            mujoco.mjr_render(renderer.rect, renderer.scene, renderer.mjr)
            rgb = np.empty((height, width, 3), np.uint8)
            mujoco.mjr_readPixels(rgb, None, renderer.rect, renderer.mjr)
            images.append(np.flipud(rgb).copy())
    finally:
        renderer.close()
    return images

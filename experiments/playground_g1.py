"""MuJoCo Playground's ``G1JoystickFlatTerrain`` (playground 0.2.0, MJX-JAX) for benchmarks.

A benchmark harness, not a project dependency: ``experiments.bench_env`` imports it only with
``--playground``. Playground's G1 model references 35 Menagerie ``unitree_g1/assets/*.STL``
files. They are visual geoms only (class ``visual``: group 2, density 0, contype/conaffinity
0); every body carries an explicit ``<inertial>`` and all contacts come from ``<pair>``s of
primitives. Without a Menagerie clone (playground would ``git clone`` it, which the device
machine cannot), the harness writes a stand-in tetrahedron for every referenced STL into a
temporary ``unitree_g1/assets`` folder and points ``mjx_env.MENAGERIE_PATH`` (read at call
time by ``registry.load`` and ``g1.base.get_assets``) at it while the env is built.
``stub_meshes_leave_dynamics_unchanged`` checks the claim: two very different stand-in sizes
compile to identical masses, inertias, contact pairs and solver options.
"""

from __future__ import annotations

import contextlib
import functools
import re
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jax
import mujoco
import numpy as np

ENV_NAME = "G1JoystickFlatTerrain"
_STL_RE = re.compile(r'file="([^"]+\.stl)"', re.IGNORECASE)


def tetrahedron_stl(scale: float = 0.01) -> bytes:
    """A valid binary STL: a closed, outward-facing tetrahedron with edges ``scale`` m."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32) * scale
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]  # counter-clockwise seen from outside
    out = [b"ghost_jax stand-in mesh".ljust(80, b"\0"), struct.pack("<I", len(faces))]
    for a, b, c in faces:
        n = np.cross(v[b] - v[a], v[c] - v[a])
        n = n / np.linalg.norm(n)
        out.append(struct.pack("<12fH", *n, *v[a], *v[b], *v[c], 0))
    return b"".join(out)


def referenced_meshes() -> list[str]:
    """Basenames of every STL file that playground's G1 MJCF files reference."""
    from mujoco_playground._src.locomotion.g1 import g1_constants

    names: set[str] = set()
    for xml in Path(str(g1_constants.ROOT_PATH / "xmls")).glob("*.xml"):
        names.update(Path(f).name for f in _STL_RE.findall(xml.read_text()))
    return sorted(names)


def write_stub_menagerie(root: Path, scale: float = 0.01) -> Path:
    """Write ``root/unitree_g1/assets/<name>.STL`` stand-ins; return ``root``."""
    assets = root / "unitree_g1" / "assets"
    assets.mkdir(parents=True, exist_ok=True)
    data = tetrahedron_stl(scale)
    for name in referenced_meshes():
        (assets / name).write_bytes(data)
    return root


@contextlib.contextmanager
def stub_menagerie(scale: float = 0.01) -> Iterator[Path]:
    """Point playground's ``MENAGERIE_PATH`` at a temporary folder of stand-in meshes."""
    from etils import epath
    from mujoco_playground._src import mjx_env

    old = mjx_env.MENAGERIE_PATH
    with tempfile.TemporaryDirectory(prefix="g1_stub_menagerie_") as tmp:
        root = write_stub_menagerie(Path(tmp), scale)
        mjx_env.MENAGERIE_PATH = epath.Path(root)
        try:
            yield root
        finally:
            mjx_env.MENAGERIE_PATH = old


def _compile_scene(scale: float) -> mujoco.MjModel:
    from etils import epath
    from mujoco_playground._src.locomotion.g1 import base, g1_constants

    with stub_menagerie(scale):
        xml = epath.Path(g1_constants.FEET_ONLY_FLAT_TERRAIN_XML).read_text()
        return mujoco.MjModel.from_xml_string(xml, assets=base.get_assets())


_DYNAMICS_FIELDS = (
    "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_subtreemass",
    "dof_armature", "dof_damping", "dof_frictionloss", "jnt_range",
    "actuator_gainprm", "actuator_biasprm", "actuator_forcerange",
    "pair_geom1", "pair_geom2", "pair_friction", "pair_dim",
    "geom_contype", "geom_conaffinity",
)


def stub_meshes_leave_dynamics_unchanged() -> bool:
    """True when 1 mm and 1 m stand-in meshes give identical dynamics-relevant model fields."""
    a, b = _compile_scene(0.001), _compile_scene(1.0)
    same = all(np.array_equal(getattr(a, f), getattr(b, f)) for f in _DYNAMICS_FIELDS)
    opts = ("timestep", "solver", "iterations", "ls_iterations", "integrator", "cone")
    same &= all(getattr(a.opt, o) == getattr(b.opt, o) for o in opts)
    return bool(same and a.npair == b.npair and a.nbody == b.nbody)


def load_env(
    num_envs: int,
    key: jax.Array,
    domain_randomization: bool = False,
    full_reset: bool = False,
    episode_length: int = 1000,
) -> tuple[Any, dict[str, Any]]:
    """Playground's G1 joystick env (impl="jax") wrapped exactly as for brax PPO training.

    Returns the batched env (``reset(keys (N, 2))``, ``step(state, actions (N, nu))``, both
    auto-resetting) and a description of how it was built.
    """
    from mujoco_playground import registry, wrapper

    with stub_menagerie():
        env = registry.load(ENV_NAME, config_overrides={"impl": "jax"})
    randomization_fn = None
    if domain_randomization:
        randomizer = registry.get_domain_randomizer(ENV_NAME)
        randomization_fn = functools.partial(randomizer, rng=jax.random.split(key, num_envs))
    wrapped = wrapper.wrap_for_brax_training(
        env, episode_length=episode_length, action_repeat=1,
        randomization_fn=randomization_fn, full_reset=full_reset,
    )
    chain = []
    e = wrapped
    while hasattr(e, "env"):
        chain.append(type(e).__module__ + "." + type(e).__qualname__)
        e = e.env
    info = {
        "env": ENV_NAME,
        "impl": "jax",
        "wrappers": chain,  # outermost first
        "domain_randomization": domain_randomization,
        "full_reset": full_reset,
        "episode_length": episode_length,
        "substeps": int(env.n_substeps),
        "ctrl_dt": float(env.dt),
        "sim_dt": float(env.sim_dt),
        "action_size": int(env.action_size),
        "stub_meshes": len(referenced_meshes()),
    }
    return wrapped, info


def model_settings(env: Any) -> tuple[mujoco.MjModel, Any]:
    """The (MuJoCo, MJX) models of a possibly wrapped playground env."""
    base = env.unwrapped
    return base.mj_model, base.mjx_model


__all__ = [
    "ENV_NAME",
    "load_env",
    "model_settings",
    "referenced_meshes",
    "stub_menagerie",
    "stub_meshes_leave_dynamics_unchanged",
    "tetrahedron_stl",
    "write_stub_menagerie",
]

"""Raw MJX physics throughput: batched ``mjx.step`` alone, with no task around it.

The env benchmark's head-to-head columns time whole environments (physics + observations,
rewards, resets). To say where the time goes, these variants time only the physics of a
model: N envs from the model's keyframe, PD targets ``ctrl0 + scale·a`` held for the env's
substeps, ``lax.scan`` over control steps (the same ``Job`` timing core as the envs).

Variants (``VARIANTS``):

* ``raw_ours``: our scene as shipped (``robots/g1/scene.xml``).
* ``raw_ours_pg_solver``: ours with Playground's solver budget (Newton 3 iterations,
  5 line-search iterations) instead of ours (4 / 8).
* ``raw_ours_4x4``: ours with 4 line-search iterations, as accurate in MJX as 8
  (``experiments/solver_budget.py``), to time what the shorter line search saves.
* ``raw_ours_6x3``: ours with 6 / 3, the more accurate budget of ``solver_budget.py``.
* ``raw_ours_pg_contacts``: ours with Playground's solver budget and a contact set like
  Playground's (the 8 sole spheres on the floor, foot-foot and hand-thigh pairs; no fall
  pairs, no other self pairs).
* ``raw_ours_lean``: that contact set and solver budget with Playground's integrator too
  (semi-implicit Euler instead of implicitfast), still at our 5 ms step.
* ``raw_playground``: Playground's ``G1JoystickFlatTerrain`` MJX model (2 ms, 10 substeps).
* ``raw_ours_warp``, ``raw_playground_warp``: the first and the last on MJX-Warp
  (``impl="warp"``, needs ``warp-lang``) instead of MJX-JAX, built by the env's own
  ``physics.make_physics``: one contact pool for the whole batch and ``njmax`` rows per env,
  ``WARP_CONTACT_SLACK`` times the MJX-JAX data's static contact and row counts.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import mujoco
from flax import struct

from ghost_jax.envs.physics import make_physics, mjx, physics_step

VARIANTS = ("raw_ours", "raw_ours_pg_solver", "raw_ours_pg_contacts", "raw_ours_lean",
            "raw_ours_4x4", "raw_ours_6x3", "raw_playground")
WARP_VARIANTS = ("raw_ours_warp", "raw_playground_warp")
WARP_CONTACT_SLACK = 1.5
_PG_LIKE_CONTACTS = ("raw_ours_pg_contacts", "raw_ours_lean")
# (Newton iterations, line-search iterations) of the variants that change our solver budget
_BUDGETS = {"raw_ours_pg_solver": (3, 5), "raw_ours_pg_contacts": (3, 5), "raw_ours_lean": (3, 5),
            "raw_ours_4x4": (4, 4), "raw_ours_6x3": (6, 3)}

# Pairs of our scene kept in the Playground-like contact set (besides the sole spheres).
_PG_LIKE_SELF_PAIRS = ("feet_cross", "left_hand_thigh", "right_hand_thigh")


@struct.dataclass
class RawState:
    data: mjx.Data
    reward: jax.Array  # (N,) pelvis height: keeps the physics live in the benchmark's sum


def our_model(variant: str) -> tuple[mujoco.MjModel, float, int]:
    """(MjModel, action scale, substeps) of one of our variants."""
    from ghost_jax.robots import load_robot

    spec = load_robot("g1")
    model = spec.mj_model()
    if variant in _PG_LIKE_CONTACTS:
        def name(i: int) -> str:
            return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(i))

        floor, feet = name(spec.floor_geom_id), {name(i) for i in spec.foot_geom_ids}
        mj_spec = mujoco.MjSpec.from_file(str(spec.scene_path))
        for pair in list(mj_spec.pairs):
            sole = pair.geomname2 == floor and pair.geomname1 in feet
            if not (sole or pair.name in _PG_LIKE_SELF_PAIRS):
                mj_spec.delete(pair)
        model = mj_spec.compile()
    if variant in _BUDGETS:
        model.opt.iterations, model.opt.ls_iterations = _BUDGETS[variant]
    if variant == "raw_ours_lean":
        model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    substeps = round(0.02 / model.opt.timestep)
    return model, 0.25, substeps


class RawPhysicsBench:
    """``reset``/``step``/``describe`` over bare MJX data, for ``bench_env.Job``."""

    def __init__(self, variant: str, num_envs: int) -> None:
        base = variant.removesuffix("_warp")
        self.impl = "warp" if variant.endswith("_warp") else "jax"
        if base == "raw_playground":
            from experiments import playground_g1

            env, info = playground_g1.load_env(num_envs, jax.random.PRNGKey(1))
            self.mj_model, own_model = playground_g1.model_settings(env)
            self.scale, self.substeps = 0.5, int(info["substeps"])
        else:
            self.mj_model, self.scale, self.substeps = our_model(base)
            own_model = None
        if self.impl == "warp":
            import warp

            warp.config.quiet = True  # no per-kernel load lines in the benchmark's log
        if own_model is not None and self.impl == "jax":  # Playground's own MJX model
            self.mjx_model, self.base_data = own_model, mjx.make_data(own_model)
        else:  # the env's constructor (for MJX-Warp: the batch's contact pool, quiet solver)
            self.mjx_model, self.base_data = make_physics(self.mj_model, self.impl, num_envs,
                                                          WARP_CONTACT_SLACK)
        key_id = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_KEY, "knees_bent")
        self.qpos0 = jnp.asarray(self.mj_model.key_qpos[key_id])
        self.ctrl0 = self.qpos0[7:7 + self.mj_model.nu]
        self.action_size = int(self.mj_model.nu)
        self.variant = variant

    @property
    def args(self) -> tuple:
        # the initial data is an argument: MJX-Warp's batch-wide contact pool is too big to
        # bake into the executable as a constant
        return (self.mjx_model, self.base_data, self.qpos0, self.ctrl0)

    def reset(self, args: tuple, keys: jax.Array) -> RawState:
        model, base_data, qpos0, ctrl0 = args

        def one(key: jax.Array) -> mjx.Data:
            noise = 0.05 * jax.random.uniform(key, qpos0[7:].shape, minval=-1.0, maxval=1.0)
            data = base_data.replace(qpos=qpos0.at[7:].add(noise), ctrl=ctrl0)
            return mjx.forward(model, data)

        data = jax.vmap(one)(keys)
        return RawState(data=data, reward=data.qpos[:, 2])

    def step(self, args: tuple, state: RawState, actions: jax.Array) -> RawState:
        model, _, _, ctrl0 = args
        step_one = jax.vmap(lambda d, c: physics_step(model, d, c, self.substeps))
        data = step_one(state.data, ctrl0 + self.scale * actions)
        return RawState(data=data, reward=data.qpos[:, 2])

    def describe(self, state: RawState) -> dict[str, Any]:
        from experiments.env_timing import physics_settings

        s = physics_settings(self.mj_model, self.mjx_model, state.data, self.substeps)
        s.update(env=f"{self.variant}: batched mjx.step only (no task, no reset)")
        if self.impl == "warp":
            s.update(naconmax=int(self.base_data._impl.naconmax),
                     njmax=int(self.base_data._impl.njmax))
        return s

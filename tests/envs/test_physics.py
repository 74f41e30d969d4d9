"""Physics sensing shared by MJX and CPU MuJoCo: body velocities from cdof, pair contact sensors.

Ground truth is MuJoCo itself: ``cvel`` from ``mj_forward`` and per-contact forces from
``mj_contactForce``; MJX-JAX is checked against its own contact and constraint arrays (what the
env read before the sensors), since its contact forces differ from CPU MuJoCo's in float32.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from ghost_jax.envs.physics import (
    body_velocities,
    contact_summary,
    make_physics,
    mjx,
    physics_ids,
    tracking_model,
)
from ghost_jax.robots import load_robot


@pytest.fixture(scope="module")
def robot():
    spec = load_robot("g1")
    model = tracking_model(spec)
    return spec, model, physics_ids(spec, model)


def _fallen_state(model: mujoco.MjModel, pitch: float, height: float) -> mujoco.MjData:
    """The knees-bent pose tipped forward by ``pitch`` rad at pelvis ``height``, moving."""
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "knees_bent")
    mujoco.mj_resetDataKeyframe(model, data, key)
    data.qpos[2] = height
    data.qpos[3:7] = [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]
    data.qvel[:] = np.random.default_rng(0).normal(size=model.nv) * 0.5
    mujoco.mj_forward(model, data)
    return data


def _feet(spec, model) -> tuple[set, set]:
    """(all foot geoms, the first foot site's side)."""
    first = model.site_bodyid[spec.feet_site_ids[0]]
    feet = set(spec.foot_geom_ids.tolist())
    return feet, {g for g in feet if model.geom_bodyid[g] == first}


def _truth(spec, ids, model, data) -> tuple[np.ndarray, int]:
    """Per-foot normal force and undesired-contact count from MuJoCo's contact list."""
    feet, left = _feet(spec, model)
    force, undesired, f = np.zeros(2), 0, np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        if c.dist >= 0:
            continue
        mujoco.mj_contactForce(model, data, i, f)
        geoms = {int(c.geom1), int(c.geom2)}
        if geoms & feet:
            force[0 if geoms & left else 1] += f[0]
        else:
            undesired += 1
    return force, undesired


def test_every_pair_has_a_sensor_and_feet_have_equal_pairs(robot):
    spec, model, ids = robot
    assert ids.foot_found_adr.shape == (2, 4)  # four sole spheres per foot
    assert ids.foot_force_adr.shape == (2, 4, 4)
    # 21 pairs: 8 foot-floor, 13 others (pelvis/torso/hands-floor and 9 self pairs)
    assert model.npair == 21 and ids.undesired_found_adr.shape == (13,)
    # sensors leave the dynamics alone: same sizes as the plain scene
    plain = spec.mj_model()
    assert (plain.nq, plain.nv, plain.nu, plain.npair) == (model.nq, model.nv, model.nu,
                                                            model.npair)


@pytest.mark.parametrize("pitch,height", [(0.0, 0.793), (1.2, 0.35), (1.5, 0.2)])
def test_contact_summary_matches_mujoco_contacts(robot, pitch, height):
    spec, model, ids = robot
    data = _fallen_state(model, pitch, height)
    force, undesired = contact_summary(ids, data)
    want_force, want_undesired = _truth(spec, ids, model, data)
    np.testing.assert_allclose(np.asarray(force), want_force, rtol=1e-5, atol=1e-4)
    assert float(undesired) == want_undesired


def test_fallen_robot_has_undesired_contacts(robot):
    _, model, ids = robot
    data = _fallen_state(model, 1.5, 0.2)
    _, undesired = contact_summary(ids, data)
    assert float(undesired) >= 1  # the test above is not vacuous


def test_body_velocities_equal_mujoco_cvel(robot):
    spec, model, ids = robot
    data = _fallen_state(model, 0.3, 0.7)
    got = np.asarray(body_velocities(ids, data.cdof, data.qvel))
    np.testing.assert_allclose(got, data.cvel[spec.tracked_body_ids], atol=1e-6)


def test_mjx_contact_summary_matches_its_constraint_forces(robot):
    """MJX-JAX's sensors against MJX-JAX's own contact slots and pyramidal facet forces."""
    spec, model, ids = robot
    cpu = _fallen_state(model, 1.2, 0.35)
    mjx_model, data = make_physics(model, "jax")
    data = data.replace(qpos=jnp.asarray(cpu.qpos), qvel=jnp.asarray(cpu.qvel))
    data = jax.jit(mjx.forward)(mjx_model, data)
    force, undesired = contact_summary(ids, data)

    contact, efc = data._impl.contact, np.asarray(data._impl.efc_force)
    dist, geom = np.asarray(contact.dist), np.asarray(contact.geom)
    adr, dim = np.asarray(contact.efc_address), np.asarray(contact.dim)
    feet, left = _feet(spec, model)
    want, want_undesired = np.zeros(2), 0
    for i in np.flatnonzero(dist < 0):
        rows = 2 * (dim[i] - 1) if dim[i] > 1 else 1
        geoms = set(geom[i].tolist())
        if geoms & feet:
            want[0 if geoms & left else 1] += efc[adr[i]:adr[i] + rows].sum()
        else:
            want_undesired += 1
    assert want.sum() > 0
    np.testing.assert_allclose(np.asarray(force), want, rtol=1e-4, atol=1e-3)
    assert float(undesired) == want_undesired


def test_tracking_model_refuses_collisions_outside_pairs(robot, monkeypatch):
    """A geom colliding through contype/conaffinity would be simulated but not sensed."""
    spec = robot[0]
    load = mujoco.MjSpec.from_file

    def with_colliding_geoms(path: str) -> mujoco.MjSpec:
        s = load(path)
        for g in s.geoms[:2]:
            g.contype, g.conaffinity = 1, 1
        return s

    monkeypatch.setattr(mujoco.MjSpec, "from_file", with_colliding_geoms)
    with pytest.raises(ValueError, match="contype/conaffinity"):
        tracking_model(spec)


def test_warp_needs_the_batch_size(robot):
    """MJX-Warp's contact pool is one array for the batch: no silent default size."""
    with pytest.raises(ValueError, match="pass num_envs"):
        make_physics(robot[1], "warp")

"""The project's G1 MJCF (robots/g1): structure, gains, FK vs the reference, MJX parity, standing.

Reference-gated tests compare with Menagerie's mesh-free MJX G1 in ../shared and skip without it.
One MJX rollout is compiled for the whole module (the slow part, ~20-30 s on a laptop CPU).
"""

from __future__ import annotations

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from ghost_jax.robots import armature_gains, load_robot

PRIMITIVES = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_BOX),
}
VISUAL_GROUP, COLLISION_GROUP = 2, 3
SITES = ("imu_in_pelvis", "imu_in_torso", "left_foot", "right_foot", "left_palm", "right_palm")
SENSORS = tuple(
    f"{kind}_{where}"
    for where in ("pelvis", "torso")
    for kind in ("gyro", "accelerometer", "local_linvel", "orientation", "upvector")
)
HOME_JOINTS = np.array(
    [-0.1, 0, 0, 0.3, -0.2, 0] * 2
    + [0, 0, 0]
    + [0.2, 0.2, 0, 1.28, 0, 0, 0]
    + [0.2, -0.2, 0, 1.28, 0, 0, 0]
)
KNEES_BENT_JOINTS = np.array(
    [-0.312, 0, 0, 0.669, -0.363, 0] * 2
    + [0, 0, 0.073]
    + [0.2, 0.2, 0, 0.6, 0, 0, 0]
    + [0.2, -0.2, 0, 0.6, 0, 0, 0]
)

# The BeyondMimic gains are soft: the two ankles give 2 * 28.5 N·m/rad while gravity tips the
# whole robot over them with m·g·h ≈ 33 kg · 9.81 m/s² · 0.6 m ≈ 200 N·m/rad, so PD targets alone
# cannot hold a stand (the reference model falls forward after ~1 s too). Standing tests add the
# simplest balance a policy would learn: an ankle strategy that shifts the ankle pitch/roll targets
# by GAIN · (COM offset over the feet). It acts only through ctrl; the model is unchanged.
BALANCE_GAIN = 20.0  # rad per metre of COM offset
ANKLE_PITCH = np.array([4, 10])  # actuator indices (left, right), checked in test_balance_indices
ANKLE_ROLL = np.array([5, 11])


@pytest.fixture(scope="module")
def spec():
    return load_robot("g1")


@pytest.fixture(scope="module")
def model(spec):
    return spec.mj_model()


@pytest.fixture(scope="module")
def reference(reference_g1_dir):
    return mujoco.MjModel.from_xml_path(str(reference_g1_dir / "scene_mjx_nomesh.xml"))


def _names(model, objtype, count):
    return [mujoco.mj_id2name(model, objtype, i) for i in range(count)]


def _balance_ctrl(xp, q0, subtree_com, site_xpos, feet, com_ref, gain):
    """Ankle-strategy targets: q0 plus gain · (COM xy − mid-feet xy − its initial value)."""
    err = subtree_com[1, :2] - site_xpos[feet, :2].mean(axis=0) - com_ref
    if xp is np:
        u = q0.copy()
        u[ANKLE_PITCH] += gain * err[0]
        u[ANKLE_ROLL] -= gain * err[1]
        return u
    return q0.at[ANKLE_PITCH].add(gain * err[0]).at[ANKLE_ROLL].add(-gain * err[1])


def _start(model, key):
    """MjData reset to a keyframe and forwarded; plus (q0, feet site ids, initial COM offset)."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(key).id)
    mujoco.mj_forward(model, data)
    feet = np.array([model.site("left_foot").id, model.site("right_foot").id])
    com_ref = data.subtree_com[1, :2] - data.site_xpos[feet, :2].mean(axis=0)
    return data, data.ctrl.copy(), feet, com_ref


def _cpu_rollout(model, key, gain, steps):
    data, q0, feet, com_ref = _start(model, key)
    qpos = np.empty((steps, model.nq))
    for i in range(steps):
        data.ctrl[:] = _balance_ctrl(np, q0, data.subtree_com, data.site_xpos, feet, com_ref, gain)
        mujoco.mj_step(model, data)
        qpos[i] = data.qpos
    return qpos


# ------------------------------------------------------------------------------------ structure


def test_compiles_in_mujoco_and_mjx(model):
    assert (model.nq, model.nv, model.nu, model.nbody) == (36, 35, 29, 31)
    assert model.njnt == 30
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert model.joint(0).name == "floating_base_joint"
    assert model.body(model.jnt_bodyid[0]).name == "pelvis"
    assert np.all(model.jnt_type[1:] == mujoco.mjtJoint.mjJNT_HINGE)
    assert model.nmesh == 0
    # every actuator is a position servo named like its joint, ctrlrange = joint range
    for i in range(model.nu):
        joint = model.actuator_trnid[i, 0]
        assert model.actuator(i).name == model.joint(joint).name
        # inheritrange stores midpoint ± half-range: equal up to one rounding
        np.testing.assert_allclose(model.actuator_ctrlrange[i], model.jnt_range[joint], atol=1e-12)
        assert model.actuator_ctrllimited[i]
        assert model.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE
    mx = mjx.put_model(model)
    assert mx.nq == 36 and mx.nu == 29


def test_physics_options(model):
    opt = model.opt
    assert opt.timestep == 0.005
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert (opt.iterations, opt.ls_iterations) == (4, 8)
    assert opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    np.testing.assert_allclose(model.dof_frictionloss[6:], 0.1)


def test_geoms_and_contacts(model, spec):
    floor = spec.floor_geom_id
    robot_geoms = [g for g in range(model.ngeom) if g != floor]
    assert model.geom(floor).type == mujoco.mjtGeom.mjGEOM_PLANE
    assert not model.geom_contype.any() and not model.geom_conaffinity.any()
    in_pair = set(model.pair_geom1) | set(model.pair_geom2)
    for g in robot_geoms:
        group = model.geom_group[g]
        assert group in (VISUAL_GROUP, COLLISION_GROUP), model.geom(g).name
        if group == COLLISION_GROUP:
            assert int(model.geom_type[g]) in PRIMITIVES, model.geom(g).name
            assert g in in_pair, f"collision geom {model.geom(g).name} is in no pair"
        else:
            assert g not in in_pair
            assert model.geom_matid[g] >= 0
    # every link renders without meshes
    bodies_with_visuals = {model.geom_bodyid[g] for g in robot_geoms if model.geom_group[g] == 2}
    assert bodies_with_visuals == set(range(1, model.nbody))
    # explicit inertials carry all the mass: massless geoms, so the sum is the inertial sum
    assert model.npair <= 24
    pairs = list(zip(model.pair_geom1, model.pair_geom2, strict=True))
    floor_pairs = [i for i, (a, b) in enumerate(pairs) if floor in (a, b)]
    self_pairs = [i for i in range(model.npair) if i not in floor_pairs]
    assert all(model.pair_dim[i] == 1 for i in self_pairs)
    assert 6 <= len(self_pairs) <= 10
    # feet: 4 sole spheres per foot, each a condim-3, friction-1 pair with the floor
    feet = set(spec.foot_geom_ids.tolist())
    assert len(feet) == 8
    for side in ("left_foot", "right_foot"):
        assert sum(model.geom(g).name.startswith(side) for g in feet) == 4
    for i in floor_pairs:
        g = pairs[i][0] if pairs[i][1] == floor else pairs[i][1]
        assert model.pair_dim[i] == 3
        if g in feet:
            assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
            np.testing.assert_allclose(model.pair_friction[i, :2], 1.0)
    assert feet <= {pairs[i][0] for i in floor_pairs} | {pairs[i][1] for i in floor_pairs}


def test_sites_sensors_camera(model):
    for name in SITES:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name) >= 0, name
    sensors = _names(model, mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor)
    assert set(SENSORS) <= set(sensors)
    track = model.camera("track")
    assert model.body(track.bodyid[0]).name == "pelvis"
    modes = mujoco.mjtCamLight
    assert int(track.mode[0]) in {int(modes.mjCAMLIGHT_TRACK), int(modes.mjCAMLIGHT_TRACKCOM)}


@pytest.mark.parametrize(
    ("key", "joints"), [("home", HOME_JOINTS), ("knees_bent", KNEES_BENT_JOINTS)]
)
def test_keyframes_rest_on_the_floor(model, spec, key, joints):
    k = model.key(key)
    np.testing.assert_allclose(k.qpos[7:], joints)
    np.testing.assert_allclose(k.ctrl, joints)
    np.testing.assert_allclose(k.qpos[3:7], [1, 0, 0, 0])
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, k.id)
    mujoco.mj_forward(model, data)
    feet = spec.foot_geom_ids
    lowest = np.min(data.geom_xpos[feet, 2] - model.geom_size[feet, 0])
    assert 0.0 <= lowest <= 1e-3
    # no pair (self or floor) is in contact: nothing pushes at t=0 but gravity
    assert data.ncon == 0
    for g1, g2 in zip(model.pair_geom1, model.pair_geom2, strict=True):
        assert mujoco.mj_geomDistance(model, data, g1, g2, 1.0, None) >= 0.0


# ---------------------------------------------------------------------------------- gains, spec


def test_gains_are_armature_derived(model, spec):
    kp, kd = armature_gains(spec.armature, spec.gain_natural_frequency_hz, spec.gain_damping_ratio)
    assert (spec.gain_natural_frequency_hz, spec.gain_damping_ratio) == (10.0, 2.0)
    np.testing.assert_allclose(spec.kp, kp, rtol=1e-9)
    np.testing.assert_allclose(spec.kd, kd, rtol=1e-9)
    # the actuators themselves carry kp (gain and bias) and kv
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], kp, rtol=1e-9)
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -kp, rtol=1e-9)
    np.testing.assert_allclose(model.actuator_biasprm[:, 2], -kd, rtol=1e-9)
    assert not model.dof_damping.any()  # all damping is the actuators' kv


def test_spec_fields(spec):
    j = spec.num_joints
    assert j == 29
    for field in ("kp", "kd", "torque_limit", "armature", "action_scale", "default_joint_pos"):
        assert getattr(spec, field).shape == (j,), field
    assert spec.joint_range.shape == (j, 2)
    lo, hi = spec.joint_range.T
    assert np.all(lo < spec.default_joint_pos) and np.all(spec.default_joint_pos < hi)
    assert np.all(spec.action_scale > 0) and np.all(spec.torque_limit > 0)
    assert np.all(spec.armature > 0)
    np.testing.assert_allclose(spec.default_joint_pos, KNEES_BENT_JOINTS)
    assert set(spec.keyframes) == {"home", "knees_bent"}
    assert spec.actuator_names == spec.joint_names


def test_balance_indices(spec):
    names = [spec.joint_names[i] for i in (*ANKLE_PITCH, *ANKLE_ROLL)]
    assert names == [
        "left_ankle_pitch_joint",
        "right_ankle_pitch_joint",
        "left_ankle_roll_joint",
        "right_ankle_roll_joint",
    ]


# ------------------------------------------------------------------------ against the reference


def test_same_names_ranges_limits_as_reference(model, reference):
    for objtype, count in (
        (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
        (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
    ):
        ours = _names(model, objtype, getattr(model, count))
        theirs = _names(reference, objtype, getattr(reference, count))
        assert ours == theirs, objtype
    ref_sites = set(_names(reference, mujoco.mjtObj.mjOBJ_SITE, reference.nsite))
    assert set(SITES) <= ref_sites
    for i in range(1, model.njnt):
        r = reference.joint(model.joint(i).name).id
        np.testing.assert_array_equal(model.jnt_range[i], reference.jnt_range[r])
        np.testing.assert_array_equal(model.jnt_actfrcrange[i], reference.jnt_actfrcrange[r])
        np.testing.assert_array_equal(model.jnt_axis[i], reference.jnt_axis[r])
        armature = reference.dof_armature[reference.jnt_dofadr[r]]
        assert model.dof_armature[model.jnt_dofadr[i]] == armature
    assert abs(model.body_mass.sum() / reference.body_mass.sum() - 1) < 0.01
    for b in range(1, model.nbody):
        mass = reference.body_mass[reference.body(model.body(b).name).id]
        np.testing.assert_allclose(model.body_mass[b], mass, rtol=1e-6)


def test_forward_kinematics_match_reference(model, reference):
    rng = np.random.default_rng(0)
    ours, theirs = mujoco.MjData(model), mujoco.MjData(reference)
    hinge = range(1, model.njnt)
    ref_joint = [reference.joint(model.joint(i).name).id for i in hinge]
    ref_adr = reference.jnt_qposadr[ref_joint]
    our_adr = model.jnt_qposadr[1:]
    bodies = np.array([reference.body(model.body(b).name).id for b in range(model.nbody)])
    sites = [(model.site(s).id, reference.site(s).id) for s in SITES]
    lo, hi = model.jnt_range[1:].T
    worst_pos = worst_ang = 0.0
    for _ in range(200):
        quat = rng.normal(size=4)
        root = np.concatenate(
            [rng.uniform(-1, 1, 2), rng.uniform(0.3, 1.2, 1), quat / np.linalg.norm(quat)]
        )
        q = rng.uniform(lo, hi)
        ours.qpos[:7] = theirs.qpos[:7] = root
        ours.qpos[our_adr] = q
        theirs.qpos[ref_adr] = q
        mujoco.mj_kinematics(model, ours)
        mujoco.mj_kinematics(reference, theirs)
        worst_pos = max(
            worst_pos,
            np.abs(ours.xpos - theirs.xpos[bodies]).max(),
            np.abs(ours.xipos - theirs.xipos[bodies]).max(),
            max(np.abs(ours.site_xpos[a] - theirs.site_xpos[b]).max() for a, b in sites),
        )
        dots = np.abs(np.sum(ours.xquat * theirs.xquat[bodies], axis=1)).clip(max=1.0)
        worst_ang = max(worst_ang, np.degrees(2 * np.arccos(dots)).max())
    assert worst_pos < 1e-3, worst_pos
    assert worst_ang < 0.5, worst_ang


# ---------------------------------------------------------------------------- MJX vs C MuJoCo

PARITY_STEPS = 200  # 1 s of physics, 50 policy steps


@pytest.fixture(scope="module")
def mjx_rollout(model):
    """Jitted MJX (float32) rollout from `home`: (gain) -> qpos (PARITY_STEPS, nq). One compile."""
    mx = mjx.put_model(model)
    data, q0, feet, com_ref = _start(model, "home")
    dx0 = mjx.make_data(mx).replace(
        qpos=jp.asarray(data.qpos, jp.float32), ctrl=jp.asarray(q0, jp.float32)
    )
    q0j, com_refj = jp.asarray(q0, jp.float32), jp.asarray(com_ref, jp.float32)

    @jax.jit
    def rollout(gain):
        def step(dx, _):
            ctrl = _balance_ctrl(jp, q0j, dx.subtree_com, dx.site_xpos, feet, com_refj, gain)
            dx = mjx.step(mx, dx.replace(ctrl=ctrl))
            return dx, dx.qpos

        return jax.lax.scan(step, mjx.forward(mx, dx0), None, length=PARITY_STEPS)[1]

    return lambda gain: np.asarray(rollout(jp.float32(gain)), dtype=np.float64)


# Tolerances, from what the two engines do rather than from what passes. Joints: frictionloss
# 0.1 N·m against kp 14.3 N·m/rad (arm motors) is a stiction band of 0.1/14.3 = 7e-3 rad in
# which a joint may come to rest; while the robot settles onto its feet (first ~0.15 s) the two
# solvers (4 Newton iterations, float32 vs float64) stop at different points inside it. Measured
# (jax 0.10 CPU, MuJoCo 4.0): joints <= 5e-3 rad during settling, <= 1e-3 rad afterwards; root
# height <= 2.6e-4 m (zero action, tipping forward, which amplifies differences) and 8e-5 m
# (balanced); root xy <= 4.5e-4 m. A real mismatch (contact parameters, gains, integrator,
# solref) moves these by centimetres.
@pytest.mark.parametrize("gain", [0.0, BALANCE_GAIN], ids=["zero_action", "balanced"])
def test_mjx_matches_mujoco(model, mjx_rollout, gain):
    ours = mjx_rollout(gain)
    cpu = _cpu_rollout(model, "home", gain, PARITY_STEPS)
    assert np.all(np.isfinite(ours))
    np.testing.assert_allclose(ours[:, 2], cpu[:, 2], atol=1e-3)
    np.testing.assert_allclose(ours[:, :2], cpu[:, :2], atol=2e-3)
    np.testing.assert_allclose(ours[:, 7:], cpu[:, 7:], atol=1e-2)
    settled = PARITY_STEPS // 4  # after 0.25 s the stiction transient is over
    np.testing.assert_allclose(ours[settled:, 7:], cpu[settled:, 7:], atol=2.5e-3)
    # Both still up after 1 s. Zero action is mid-fall by then (see BALANCE_GAIN), so only the
    # balanced run is asserted to stand near its start height.
    assert ours[-1, 2] > 0.6 and cpu[-1, 2] > 0.6
    if gain:
        assert np.all(cpu[:, 2] > 0.75) and np.all(ours[:, 2] > 0.75)


def test_knees_bent_stands_for_two_seconds(model):
    steps = round(2.0 / model.opt.timestep)
    qpos = _cpu_rollout(model, "knees_bent", BALANCE_GAIN, steps)
    z0 = model.key("knees_bent").qpos[2]
    assert np.abs(qpos[:, 2] - z0).max() < 0.05
    quat = qpos[-1, 3:7]
    up_z = 1 - 2 * (quat[1] ** 2 + quat[2] ** 2)  # pelvis z-axis, world z component
    assert up_z > np.cos(np.radians(10))
    assert np.abs(qpos[-1, :2] - qpos[0, :2]).max() < 0.05  # no drifting or sliding away


def test_actuators_out_of_joint_order_are_refused(tmp_path):
    """Clips, FK and the env write joint angles into qpos[7:] in actuator order; a robot whose
    actuators are listed in another order would be driven and tracked wrongly, so it is refused."""
    import shutil

    from ghost_jax.paths import robots_dir
    from ghost_jax.robots.spec import RobotSpecError

    shutil.copytree(robots_dir() / "g1", tmp_path / "g1w")
    xml = tmp_path / "g1w" / "g1.xml"
    lines = xml.read_text().splitlines(keepends=True)
    waist = [i for i, line in enumerate(lines) if "<position name=" in line and "waist_" in line]
    first = next(i for i, line in enumerate(lines) if "<position name=" in line)
    moved = [lines[i] for i in waist]
    rest = [line for i, line in enumerate(lines) if i not in waist]
    xml.write_text("".join(rest[:first] + moved + rest[first:]))
    with pytest.raises(RobotSpecError, match=r"actuator 0 \(waist_yaw_joint\) drives"):
        load_robot("g1w", root=tmp_path)

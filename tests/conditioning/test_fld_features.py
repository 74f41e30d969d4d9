"""FLD features (base-frame velocities, gravity, joints), windows, and the prediction helpers."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.conditioning.fld.features import (
    feature_weights,
    fld_feature_slices,
    fld_features,
    fld_windows,
    window_starts,
)
from ghost_jax.conditioning.fld.model import PAE
from ghost_jax.conditioning.fld.predict import (
    fit_latent_dynamics,
    fld_predict,
    joint_groups,
    prediction_errors,
    segments,
)
from ghost_jax.conditioning.fld.train import FLDParams
from ghost_jax.conditioning.motion_ae import FeatureStats
from ghost_jax.motion.clip import MotionClip
from ghost_jax.motion.library import build_library
from ghost_jax.robots import load_robot


@pytest.fixture(scope="module")
def spec():
    return load_robot("g1")


def test_features_in_the_base_frame(spec):
    """A root facing +y (yaw 90°) moving along world +x at 1 m/s: base-frame velocity
    (0, -1, 0); upright: gravity (0, 0, -1); joints as given."""
    t = 30
    root_pos = np.stack([np.arange(t) / 50.0, np.zeros(t), np.full(t, 0.8)], 1)
    quat = np.tile([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)], (t, 1))
    joints = np.tile(np.linspace(-0.2, 0.2, spec.num_joints), (t, 1))
    lib = build_library([MotionClip("slide", "test", 50.0, root_pos, quat, joints)], spec)
    x = np.asarray(fld_features(lib))
    s = fld_feature_slices(spec.num_joints)
    chex.assert_shape(x, (t, 9 + spec.num_joints))
    np.testing.assert_allclose(x[:, s["root_lin_vel"]], np.tile([0, -1, 0], (t, 1)), atol=1e-5)
    np.testing.assert_allclose(x[:, s["root_ang_vel"]], 0.0, atol=1e-5)
    np.testing.assert_allclose(x[:, s["gravity"]], np.tile([0, 0, -1], (t, 1)), atol=1e-6)
    np.testing.assert_allclose(x[:, s["joint_pos"]], joints, atol=1e-6)
    assert fld_windows(lib, 10).shape == (21, 10, x.shape[1])
    with pytest.raises(ValueError, match="wrap short clips"):
        fld_windows(lib, 31)


def test_window_starts_and_weights():
    np.testing.assert_array_equal(window_starts(np.array([5, 2, 4]), np.array([0, 5, 7]), 3),
                                  [0, 1, 2, 7, 8])
    w = feature_weights(2)
    np.testing.assert_array_equal(w, [2, 2, 2, 0.5, 0.5, 0.5, 1, 1, 1, 1, 1])


def test_joint_groups_of_the_g1(spec):
    g = joint_groups(spec.joint_names)
    assert len(g["leg"]) == 12 and len(g["arm"]) == 14
    assert all("waist" not in spec.joint_names[i] for i in np.concatenate([g["leg"], g["arm"]]))


def test_latent_linear_dynamics_recovered():
    rng = np.random.default_rng(0)
    a = np.array([[0.9, -0.2], [0.2, 0.9]])
    c = np.array([0.1, -0.3])
    z = rng.normal(size=(200, 2))
    got_a, got_c = fit_latent_dynamics(z, z @ a.T + c)
    np.testing.assert_allclose(got_a, a, atol=1e-6)
    np.testing.assert_allclose(got_c, c, atol=1e-6)


def test_segments_and_errors():
    feats = np.arange(20.0)[:, None] * np.ones((1, 9 + 2))
    seg = segments(feats, np.array([0, 12]), np.array([12, 8]), length=5, stride=3)
    assert seg.shape == (5, 5, 11)  # starts 0, 3, 6 in the first clip, 12, 15 in the second
    np.testing.assert_array_equal(seg[:, 0, 0], [0, 3, 6, 12, 15])
    pred = np.zeros((1, 2, 11))
    target = np.zeros((1, 2, 11))
    target[..., 0:3] = 2.0  # lin vel error 2 -> MSE 4
    target[..., 9] = 1.0  # joint 0 (an "arm") error 1
    err = prediction_errors(pred, target, 2, {"arm": np.array([0]), "leg": np.array([1])})
    assert err == {"vel": 4.0, "arm": 1.0, "leg": 0.0}


def test_fld_predict_shapes_and_last_frames():
    model = PAE(num_features=4, window=7, channels=2, hidden=(4,), dt=0.02)
    params = FLDParams(model.init(jax.random.PRNGKey(0)),
                       FeatureStats(jnp.full(4, 1.0), jnp.full(4, 2.0)))
    hist = jax.random.normal(jax.random.PRNGKey(1), (3, 7, 4))
    pred = fld_predict(model, params, hist, 5)
    chex.assert_shape(pred, (3, 5, 4))
    p = model.parameters(params.net, params.stats.standardize(hist))
    third = model.propagate(params.net, p, jnp.array([3]))[0, :, -1]  # 3 frames on, last frame
    np.testing.assert_allclose(pred[:, 2], params.stats.destandardize(third), rtol=1e-5)

"""PAE / FLD model: FFT parameters in Hz, propagation of a pure sine, the N-step loss."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ghost_jax.conditioning.fld.model import (
    PAE,
    PeriodicParams,
    advance,
    fft_parameters,
    fld_loss,
    periodic_latent,
    time_grid,
    wrap_phase,
)

H, DT = 31, 0.02


def _sine(f: float, a: float, b: float, phase: float, t: np.ndarray) -> np.ndarray:
    return a * np.sin(2 * np.pi * (f * t + phase)) + b


def test_fft_parameters_of_a_sinusoid_exact():
    # frequencies on FFT bins: k / (H·dt) Hz, here 3 and 5 bins of a 0.62 s window
    f = np.array([3, 5]) / (H * DT)
    a, b, ph = np.array([0.7, 1.3]), np.array([0.25, -0.4]), np.array([0.1, -0.3])
    t = np.asarray(time_grid(H, DT))
    z = np.stack([_sine(f[c], a[c], b[c], ph[c], t) for c in range(2)], axis=-1)  # (H, 2)
    got_f, got_a, got_b = fft_parameters(jnp.asarray(z, jnp.float32), DT)
    # exact up to float32 rounding; Hz, not cycles per window (pitfall i)
    np.testing.assert_allclose(got_f, f, rtol=1e-6)
    np.testing.assert_allclose(got_a, a, rtol=1e-6)
    np.testing.assert_allclose(got_b, b, atol=1e-6)


def test_phase_head_recovers_phase_exactly():
    """With the head set to the sin / cos projections of the channel's frequency, the phase
    read at the window's centre is the sinusoid's phase."""
    model = PAE(num_features=3, window=H, channels=2, hidden=(4,), dt=DT)
    net = model.init(jax.random.PRNGKey(0))
    t = np.asarray(time_grid(H, DT))
    f = np.array([2, 4]) / (H * DT)
    w = np.stack([np.stack([np.sin(2 * np.pi * fc * t), np.cos(2 * np.pi * fc * t)], -1)
                  for fc in f])  # (C, H, 2)
    net["params"]["phase_w"] = jnp.asarray(w)
    net["params"]["phase_b"] = jnp.zeros((2, 2))
    ph = np.array([0.2, -0.45])
    z = np.stack([_sine(f[c], 0.9, 0.3, ph[c], t) for c in range(2)], -1)[None]  # (1, H, 2)
    s = model._net.apply(net, jnp.asarray(z), method=type(model._net).phase_head)
    got = np.arctan2(s[..., 1], s[..., 0]) / (2 * np.pi)
    np.testing.assert_allclose(got[0], ph, atol=1e-6)


def test_propagation_of_a_pure_sine_is_the_shifted_sine():
    p = PeriodicParams(f=jnp.array([1.3, 2.1]), a=jnp.array([0.5, 1.0]),
                       b=jnp.array([0.1, -0.2]), phase=jnp.array([0.05, 0.4]))
    t = time_grid(H, DT)
    steps = jnp.array([0, 1, 7, 40])
    z = periodic_latent(advance(p, steps, DT), t)  # (4, H, 2)
    chex.assert_shape(z, (4, H, 2))
    for n, i in enumerate(np.asarray(steps)):
        shifted = periodic_latent(p, t + i * DT)  # the sine i frames later
        np.testing.assert_allclose(z[n], shifted, atol=1e-5)
    # and the wrapped phase gives the same curves
    adv = advance(p, steps, DT)
    z_wrapped = periodic_latent(adv._replace(phase=wrap_phase(adv.phase)), t)
    np.testing.assert_allclose(z_wrapped, z, atol=1e-5)
    assert np.all(np.abs(wrap_phase(adv.phase)) <= 0.5)


def test_nstep_loss_hand_example():
    """fld_loss equals the sum written out window by window from the model's own pieces."""
    model = PAE(num_features=1, window=5, channels=1, hidden=(1,), dt=0.1)
    net = model.init(jax.random.PRNGKey(0))
    seq = jax.random.normal(jax.random.PRNGKey(1), (2, 5 + 3 - 1, 1))
    std, w = jnp.array([2.0]), jnp.array([1.5])
    loss = fld_loss(model, net, seq, std, w, horizon=3)
    p = model.parameters(net, seq[:, :5])
    manual = 0.0
    for i in range(3):
        pred = model.decode(net, advance(p, jnp.array([i]), 0.1))[0]  # (B, 5, 1)
        err = (pred - seq[:, i : i + 5]) * 2.0 * 1.5
        manual += jnp.mean(jnp.sum(err**2, -1))
    np.testing.assert_allclose(loss, manual, rtol=1e-5)
    # N = 1 is the PAE: only the first window counts
    pae = fld_loss(model, net, seq[:, :5], std, w, horizon=1)
    pred0 = model.decode(net, p)
    np.testing.assert_allclose(pae, jnp.mean(jnp.sum(((pred0 - seq[:, :5]) * 3.0) ** 2, -1)),
                               rtol=1e-5)
    # a subset of offsets scales by N / k; all offsets give the full loss
    np.testing.assert_allclose(fld_loss(model, net, seq, std, w, 3, offsets=jnp.arange(3)),
                               loss, rtol=1e-6)
    with pytest.raises(ValueError, match="H \\+ N - 1"):
        fld_loss(model, net, seq, std, w, horizon=2)


def test_propagated_latent_on_numbers():
    """The propagated latent curves of a 2-frame window, against numbers worked by hand."""
    p = PeriodicParams(f=jnp.array([1.0]), a=jnp.array([2.0]), b=jnp.array([0.5]),
                       phase=jnp.array([0.0]))
    t = time_grid(2, 0.25)  # (-0.125, 0.125)
    z = periodic_latent(advance(p, jnp.array([0, 1]), 0.25), t)[..., 0]  # (2, 2)
    # i = 0: 2 sin(2π·∓0.125) + 0.5 = 0.5 ∓ √2; i = 1: phase + 0.25 → 2 cos(∓π/4) + 0.5
    np.testing.assert_allclose(z, [[0.5 - np.sqrt(2), 0.5 + np.sqrt(2)],
                                   [0.5 + np.sqrt(2), 0.5 + np.sqrt(2)]], atol=1e-6)


def test_model_shapes():
    model = PAE(num_features=6, window=H, channels=3, hidden=(8, 8), dt=DT)
    net = model.init(jax.random.PRNGKey(0))
    x = jnp.zeros((4, H, 6))
    p = model.parameters(net, x)
    for v in p:
        chex.assert_shape(v, (4, 3))
    chex.assert_shape(model.decode(net, p), (4, H, 6))
    chex.assert_shape(model.propagate(net, p, jnp.arange(5)), (5, 4, H, 6))
    assert np.all(np.abs(np.asarray(p.phase)) <= 0.5)


class _LatentIsOutput(PAE):
    """A PAE whose encoder returns fixed parameters and whose decoder is the identity on the
    latent curves (D = C), so the N-step loss can be worked out by hand."""

    def parameters(self, net, x):
        one = jnp.ones((x.shape[0], 1))
        return PeriodicParams(f=one, a=2 * one, b=0.5 * one, phase=0 * one)

    def decode(self, net, p):
        return periodic_latent(p, time_grid(self.window, self.dt))


def test_nstep_loss_worked_by_hand():
    """H = 2, dt = 0.25, f = 1 Hz, a = 2, b = 0.5, φ = 0, targets 0 (3 frames, N = 2).
    Window 0 decodes to 0.5 ∓ √2: mean square (2·0.25 + 2·2) / 2 = 2.25. Window 1 (phase +1/4)
    to 0.5 + √2 twice: (0.5 + √2)² = 2.25 + √2. L = 4.5 + √2, times (w·std)²."""
    model = _LatentIsOutput(num_features=1, window=2, channels=1, hidden=(1,), dt=0.25)
    seq = jnp.zeros((1, 3, 1))
    got = fld_loss(model, None, seq, jnp.array([3.0]), jnp.array([2.0]), horizon=2)
    np.testing.assert_allclose(got, (4.5 + np.sqrt(2)) * 36.0, rtol=1e-5)
    pae = fld_loss(model, None, seq[:, :2], jnp.array([1.0]), jnp.array([1.0]), horizon=1)
    np.testing.assert_allclose(pae, 2.25, rtol=1e-5)

"""DRAIL vs. GAN on the 2-D skill toy: separation, rewards, encoder recovery, K-draw variance.

The toy (``ghost_jax.testing.skill_toy``): expert points on a ring of radius 1.5, agent points
0.5·z + N(0, 0.1²) for latents z on S^1, so the expert distribution is known and the agent's
point tells its latent. Each discriminator is trained with the skill learner
(``ghost_jax.skills.make_skill_learner``: Adam, replay on) next to a vMF encoder, then
measured on fresh samples:

- AUC of the discriminator logit, expert vs. agent (DRAIL's logit averages K = 8 draws);
- mean policy reward on expert and on agent points;
- the encoder's alignment mean(μ_qᵀz) on agent points;
- DRAIL only: the reward's variance over 64 keys at 64 fixed points, for K = 1, 2, 8, 32.

    python -m experiments.skills_toy --out experiments/results/skills_toy.json
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from experiments.records import device_fields, provenance, versions, write_record
from ghost_jax.skills import (
    DrailConfig,
    EncoderConfig,
    GanConfig,
    SkillUpdateConfig,
    make_discriminator,
    make_encoder,
    make_skill_learner,
    sample_latents,
)
from ghost_jax.testing.skill_toy import agent_blob, auc, expert_ring


def train(disc_cfg: DrailConfig | GanConfig, steps: int, batch: int, seed: int
          ) -> tuple[Any, Any, Any, float]:
    """Train the discriminator and encoder on the toy; returns them, their state and seconds."""
    disc = make_discriminator(disc_cfg, 2)
    encoder = make_encoder(EncoderConfig(hidden=(16,), latent_size=2), 2)
    learner = make_skill_learner(disc, encoder, SkillUpdateConfig(
        disc_lr=3e-3, enc_lr=3e-3, replay_capacity=1024, replay_keep_prob=0.5))

    def step(state, key):
        key_e, key_z, key_a, key_u, key_s = jax.random.split(key, 5)
        z = sample_latents(key_z, batch, 2)
        agent = agent_blob(key_a, z)
        state, metrics = learner.update(state, expert_ring(key_e, batch), agent, z, key_u)
        return learner.store(state, agent, key_s), metrics

    @jax.jit
    def run(key):
        key_init, key_steps = jax.random.split(key)
        return jax.lax.scan(step, learner.init(key_init), jax.random.split(key_steps, steps))[0]

    start = time.perf_counter()
    state = jax.block_until_ready(run(jax.random.PRNGKey(seed)))
    return disc, encoder, state, time.perf_counter() - start


def evaluate(disc: Any, encoder: Any, state: Any) -> dict[str, float]:
    """AUC, rewards and encoder alignment on 1024 fresh expert and agent points."""
    key_e, key_z, key_a, key_1, key_2 = jax.random.split(jax.random.PRNGKey(123), 5)
    z = sample_latents(key_z, 1024, 2)
    expert, agent = expert_ring(key_e, 1024), agent_blob(key_a, z)
    logit, reward = jax.jit(disc.logit), jax.jit(disc.reward)
    p = state.disc_params
    mu_q = encoder.mean_direction(state.enc_params, agent)
    return {
        "auc": auc(logit(p, expert, key_1), logit(p, agent, key_2)),
        "reward_expert": float(jnp.mean(reward(p, expert, key_1))),
        "reward_agent": float(jnp.mean(reward(p, agent, key_2))),
        "encoder_alignment": float(jnp.mean(jnp.sum(mu_q * z, axis=-1))),
    }


def draw_variance(cfg: DrailConfig, state: Any, draws: Sequence[int]) -> dict[str, float]:
    """Mean over 64 fixed points of the reward's variance over 64 keys, per K."""
    points = jnp.concatenate([expert_ring(jax.random.PRNGKey(1), 32),
                              agent_blob(jax.random.PRNGKey(2), 0.5 * jnp.ones((32, 2)))])
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    out = {}
    for k in draws:
        disc = make_discriminator(DrailConfig(**{**cfg.__dict__, "reward_draws": k}), 2)
        rewards = jax.jit(jax.vmap(disc.reward, in_axes=(None, None, 0)))(
            state.disc_params, points, keys)
        out[str(k)] = float(jnp.mean(jnp.var(rewards, axis=0)))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    configs = {"drail": DrailConfig(hidden=(32, 32), reward_draws=8),
               "gan": GanConfig(hidden=(32, 32))}
    record: dict[str, Any] = {
        **provenance("experiments.skills_toy", sys.argv[1:] if argv is None else argv),
        **device_fields(), "host": "2-core dev CPU, shared (timings include compiling)",
        "versions": versions(["flax", "optax"]),
        "setup": {"steps": args.steps, "batch": args.batch, "seed": args.seed,
                  "hidden": [32, 32], "encoder_hidden": [16], "lr": 3e-3},
        "rows": {},
    }
    for name, cfg in configs.items():
        disc, encoder, state, seconds = train(cfg, args.steps, args.batch, args.seed)
        row = {**evaluate(disc, encoder, state), "train_seconds_with_compile": seconds}
        if isinstance(cfg, DrailConfig):
            row["reward_variance_by_draws"] = draw_variance(cfg, state, (1, 2, 8, 32))
        record["rows"][name] = row
        print(name, row, flush=True)
        if args.out is not None:
            write_record(args.out, record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

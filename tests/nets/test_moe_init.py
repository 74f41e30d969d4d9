"""Regression: a full-size MoE actor initialises under jit on the CPU (no XLA deadlock)."""

from __future__ import annotations

import subprocess
import sys

SCRIPT = """
import jax
from ghost_jax.nets.actor_critic import NetworkConfig, make_actor_critic
net = make_actor_critic(NetworkConfig(kind="moe"), 294, 645, 29)
params = jax.block_until_ready(jax.jit(net.init)(jax.random.PRNGKey(0)))
print(params["actor"]["experts"]["hidden_0"]["kernel"].shape)
"""


def test_full_size_moe_initialises_under_jit():
    # Several vmapped orthogonal initialisers in one jit used to hang XLA's CPU runtime; run
    # in a subprocess so a regression fails on the timeout instead of hanging the suite.
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == "(5, 294, 512)"

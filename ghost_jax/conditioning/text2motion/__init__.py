"""Text -> motion-latent generator: a prefix-conditioned latent diffusion model with CFG and EMA.

Captions (embedded by a ``TextEmbedder``) condition a DiT that denoises fixed windows of motion
latents (``model``); pairs come from captioned clip segments (``data``); training is one
compiled update (``train``); sampling chains windows and switches prompts (``sample``); a run
directory keeps it (``run``).

Why fixed windows with a learned prefix rather than one long sequence or RePaint-style
inpainting: captioned segments and requested clips have any length, and a prompt switch is a
continuation from motion the new prompt did not make; training on windows whose first k
frames are given (k = 0 half of the time) makes "start", "go on" and "switch" one operation
that stays exact with few DDIM steps, where replacing known frames only at each step's noise
level needs many steps to blend.
"""

from ghost_jax.conditioning.text2motion.data import (
    SegmentLike,
    SegmentTable,
    TextEmbedder,
    build_table,
    sample_windows,
)
from ghost_jax.conditioning.text2motion.model import MotionDenoiser, Text2MotionConfig
from ghost_jax.conditioning.text2motion.sample import (
    generate_latents,
    guided_x0,
    plan_windows,
    sample_window,
    switch_jerk,
)
from ghost_jax.conditioning.text2motion.train import (
    T2MState,
    T2MTrainConfig,
    ema_decay,
    ema_update,
    make_train,
)

__all__ = [
    "MotionDenoiser",
    "SegmentLike",
    "SegmentTable",
    "T2MState",
    "T2MTrainConfig",
    "Text2MotionConfig",
    "TextEmbedder",
    "build_table",
    "ema_decay",
    "ema_update",
    "generate_latents",
    "guided_x0",
    "make_train",
    "plan_windows",
    "sample_window",
    "sample_windows",
    "switch_jerk",
]

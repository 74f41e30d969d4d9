"""Phase, frequency and amplitude of every FLD latent channel over a clip, and their plot."""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from ghost_jax.conditioning.fld.features import fld_features
from ghost_jax.conditioning.fld.model import PAE, wrap_phase
from ghost_jax.conditioning.fld.train import FLDParams
from ghost_jax.motion.library import MotionLibrary


def clip_latents(model: PAE, params: FLDParams, lib: MotionLibrary, clip: int = 0
                 ) -> dict[str, np.ndarray]:
    """Per-window parameters of one clip: ``time`` (W,) s of each window's middle frame,
    ``phase`` (wrapped, cycles), ``f`` (Hz), ``a``, ``b``, each (W, C), for the W windows of
    H frames inside the clip (a ValueError if it is shorter)."""
    start, length = int(lib.clip_start[clip]), int(lib.clip_length[clip])
    if length < model.window:
        raise ValueError(f"clip {lib.clip_names[clip]} has {length} frames at {lib.fps} fps, "
                         f"the FLD window {model.window}")
    x = np.asarray(fld_features(lib))[start : start + length]
    idx = np.arange(length - model.window + 1)[:, None] + np.arange(model.window)[None, :]
    p = jax.jit(model.parameters)(params.net, params.stats.standardize(x[idx]))
    time = (idx[:, 0] + (model.window - 1) / 2) / lib.fps
    return {"time": time, "phase": np.asarray(wrap_phase(p.phase)), "f": np.asarray(p.f),
            "a": np.asarray(p.a), "b": np.asarray(p.b)}


def plot_latents(latents: dict[str, np.ndarray], out: Path, title: str = "") -> Path:
    """Three panels (phase, frequency, amplitude) with one line per channel, as an image."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for ax, key, label in zip(axes, ("phase", "f", "a"),
                              ("phase (cycles)", "frequency (Hz)", "amplitude"), strict=True):
        for c in range(latents[key].shape[1]):
            style = "." if key == "phase" else "-"
            ax.plot(latents["time"], latents[key][:, c], style, ms=2, lw=1, label=f"ch {c}")
        ax.set_ylabel(label)
    axes[0].legend(ncol=8, fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s, window centre)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out

"""``ghost-jax train text-evaluator`` and ``ghost-jax eval text2motion``.

The evaluator is trained once (on the training captions of every fold but the held-out one)
and saved; ``eval text2motion`` reuses it, holds out the same clips, and refuses an evaluator
that saw them. A text-to-motion run becomes a ``generate(texts, num_frames)`` callable through
a generator loader (``load_generator``) that the caller passes in; ``--run real`` uses the real
held-out motion itself (the protocol's reference: retrieval at the ceiling, FID near the floor).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ghost_jax.motion.clip import MotionClip
from ghost_jax.robots.spec import RobotSpec

# load_generator(run_dir, spec, fps) -> generate(texts, num_frames): ``num_frames`` frames at
# ``fps`` (the evaluator's frame rate); the clips may have any fps but must last that long.
GeneratorLoader = Callable[[Path, RobotSpec, float],
                           Callable[[list[str], int], list[MotionClip]]]
REAL_RUN = "real"


@dataclasses.dataclass(frozen=True)
class TrainTextEvaluator:
    """Train the text-motion evaluator (dual encoder) on training captions of training clips."""

    captions: Path
    """Caption file (``ghost_jax.motion.captions.load_captions``)."""
    out: Path
    """Directory of the saved evaluator (config.json, params.npz, metrics.json)."""
    motions: tuple[str, ...] = ()
    """Motion files (CSV, npz, pkl) holding the captioned clips; empty: the built-in set."""
    fps: float | None = None
    """Frame rate of motion files that carry none."""
    num_folds: int = 5
    test_fold: int = 0
    """The fold of clips held out from training (``eval text2motion`` evaluates on it)."""
    split_seed: int = 0
    window_s: float = 2.0
    stride_s: float = 0.5
    eval_fps: float = 30.0
    """Frame rate of the evaluator's motion windows."""
    embed_dim: int = 128
    motion_width: int = 128
    motion_layers: int = 3
    steps: int = 3000
    batch_size: int = 64
    learning_rate: float = 3e-4
    seed: int = 0
    robot: str = "g1"


@dataclasses.dataclass(frozen=True)
class EvalText2Motion:
    """Evaluate a text-to-motion run on held-out captions (retrieval, FID/KID, physics)."""

    run: str
    """Text-to-motion run directory, or ``real`` (the real held-out motion as the generator)."""
    evaluator: Path
    """A saved evaluator (``ghost-jax train text-evaluator``); its split is reused."""
    captions: Path
    motions: tuple[str, ...] = ()
    fps: float | None = None
    out: Path | None = None
    """Result JSON (default: RUN/eval_text2motion.json; required with ``--run real``)."""
    samples_per_text: int = 3
    num_boot: int = 200
    robot: str = "g1"


def _data(cmd: TrainTextEvaluator | EvalText2Motion, segments: Sequence[Any] | None
          ) -> tuple[RobotSpec, list[MotionClip], list[Any]]:
    """(robot, clips, caption segments). Without given ``segments``, those of ``cmd.captions``,
    with the clips renamed to their caption keys (the names the segments use)."""
    from ghost_jax.motion.captions import keyed_clips, load_captions
    from ghost_jax.motion.library import load_clips
    from ghost_jax.robots import load_robot

    spec = load_robot(cmd.robot)
    clips = load_clips(spec, cmd.motions, cmd.fps)
    if segments is not None:
        return spec, clips, list(segments)
    captions = load_captions(Path(cmd.captions))
    return spec, keyed_clips(captions, clips), list(captions.segments)


def load_embedder() -> Any:
    """The frozen sentence encoder (MiniLM; ImportError naming the ``text`` extra without it)."""
    from ghost_jax.conditioning.text import load_text_encoder

    return load_text_encoder()


def run_train_text_evaluator(cmd: TrainTextEvaluator, embedder: Any = None,
                             segments: Sequence[Any] | None = None) -> int:
    """Train and save the evaluator; ``embedder`` and ``segments`` default to the project's
    text encoder and the segments of ``cmd.captions``."""
    from ghost_jax.eval.text_motion import (
        EncoderConfig,
        TrainConfig,
        WindowConfig,
        as_segments,
        save_evaluator,
        train_evaluator,
        train_test_clips,
    )
    if (Path(cmd.out) / "config.json").exists():
        raise ValueError(f"{cmd.out}: already holds a saved evaluator; choose another --out")
    spec, clips, segments = _data(cmd, segments)
    segments = as_segments(segments)
    train_clips, test_clips = train_test_clips([s.clip for s in segments], cmd.num_folds,
                                               cmd.test_fold, cmd.split_seed)
    windows = WindowConfig(fps=cmd.eval_fps, window_s=cmd.window_s, stride_s=cmd.stride_s)
    train = TrainConfig(steps=cmd.steps, batch_size=cmd.batch_size,
                        learning_rate=cmd.learning_rate, seed=cmd.seed,
                        log_every=min(100, cmd.steps))
    embedder = embedder if embedder is not None else load_embedder()
    enc = EncoderConfig(embed_dim=cmd.embed_dim, motion_width=cmd.motion_width,
                        motion_layers=cmd.motion_layers)
    evaluator, history = train_evaluator(spec, clips, segments, embedder, train_clips, enc,
                                         windows, train)
    split = {"num_folds": cmd.num_folds, "test_fold": cmd.test_fold,
             "split_seed": cmd.split_seed, "test_clips": list(test_clips)}
    save_evaluator(evaluator, cmd.out, extra={"split": split, "captions": str(cmd.captions)})
    (Path(cmd.out) / "metrics.json").write_text(json.dumps(history, indent=1))
    print(f"evaluator saved to {cmd.out} ({len(train_clips)} training clips, "
          f"{len(test_clips)} held out; final loss {history[-1]['loss']:.4f})")
    return 0


def _no_loader(run_dir: Path, spec: RobotSpec, fps: float):
    raise ValueError(f"{run_dir}: no text-to-motion run loader is wired into this command; "
                     "use --run real for the real-motion reference")


def run_eval_text2motion(cmd: EvalText2Motion, load_generator: GeneratorLoader = _no_loader,
                         embedder: Any = None, segments: Sequence[Any] | None = None) -> int:
    """Run the protocol; ``load_generator(run_dir, spec, fps)`` turns a T2M run into ``generate``
    (``embedder`` and ``segments`` as in ``run_train_text_evaluator``)."""
    from ghost_jax.eval.text_motion import (
        ProtocolConfig,
        load_evaluator,
        real_motion_generator,
        run_protocol,
    )
    from ghost_jax.runs import read_run_config

    if cmd.run == REAL_RUN and cmd.out is None:
        raise ValueError("--run real needs --out (there is no run directory to write into)")
    evaluator = load_evaluator(cmd.evaluator)
    split = read_run_config(cmd.evaluator).get("split", {})
    spec, clips, segments = _data(cmd, segments)
    if cmd.run == REAL_RUN:
        generate = real_motion_generator(clips, segments, evaluator.windows.fps)
    else:
        generate = load_generator(Path(cmd.run), spec, evaluator.windows.fps)
    cfg = ProtocolConfig(num_folds=split.get("num_folds", 5), test_fold=split.get("test_fold", 0),
                         split_seed=split.get("split_seed", 0),
                         samples_per_text=cmd.samples_per_text, num_boot=cmd.num_boot)
    embedder = embedder if embedder is not None else load_embedder()
    result = run_protocol(spec, clips, segments, embedder, generate, cfg, evaluator=evaluator)
    result = {**result, "run": cmd.run, "evaluator": str(cmd.evaluator)}
    out = Path(cmd.out) if cmd.out is not None else Path(cmd.run) / "eval_text2motion.json"
    out.write_text(json.dumps(result, indent=1, allow_nan=False))
    gen, ceil = result["retrieval"]["generated"], result["retrieval"]["real_matched"]
    print(f"R@1 {gen['recall']['R@1']:.3f} (real {ceil['recall']['R@1']:.3f}, chance "
          f"{gen['chance']['R@1']:.3f}); FID {result['fid']['value']:.4f} "
          f"[{result['fid']['ci_low']:.4f}, {result['fid']['ci_high']:.4f}]; written to {out}")
    return 0

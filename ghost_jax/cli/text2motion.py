"""``ghost-jax train text2motion`` and ``ghost-jax generate``: text -> motion latents -> clip."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

MAX_PROMPT_TOKENS = 128
"""Longest prompt (MiniLM tokens, [CLS] and [SEP] included)."""


@dataclasses.dataclass(frozen=True)
class TrainText2Motion:
    """Train the text -> motion-latent generator (latent diffusion, CFG, EMA) on captions."""

    latent_run: Path
    """Latent run directory (``ghost-jax train latent``) whose latents are generated."""
    captions: Path
    """Captions file (``ghost_jax/data/captions/captions.json`` schema)."""
    out: Path
    """Run directory (config.json, checkpoints/, metrics.csv, tb/)."""
    motions: tuple[str, ...] = ()
    """Motion files the captions index; empty: the latent run's motions."""
    fps: float | None = None
    """Frame rate of --motions files that carry none."""
    steps: int = 20_000
    """Gradient steps (rounded up to whole updates)."""
    minutes: float | None = None
    """Wall-clock budget of this call; checkpoints and stops (continue with --resume)."""
    resume: bool = False
    window: int = 100
    """Latents per generated window (100 = 2 s at 50 Hz)."""
    patch: int = 4
    """Latents per transformer token."""
    width: int = 128
    depth: int = 4
    heads: int = 4
    diffusion_steps: int = 100
    sample_steps: int = 10
    """DDIM steps at generation (stored in the run)."""
    max_prefix: int = 50
    overlap: int = 25
    """Known frames each continuation window (and a prompt switch) starts from."""
    batch_size: int = 64
    learning_rate: float = 2e-4
    cond_drop: float = 0.1
    """Probability of dropping the caption in training (classifier-free guidance)."""
    ema_decay: float = 0.999
    steps_per_update: int = 50
    checkpoint_every: int = 10
    seed: int = 0
    test_fold: int | None = None
    """Hold out this fold of the captioned clips (the evaluator's split; default: none)."""
    num_folds: int = 5
    split_seed: int = 0


@dataclasses.dataclass(frozen=True, kw_only=True)
class PromptArgs:
    """What ``generate`` and ``run`` share: the prompts and how they are sampled."""

    text: str
    """What the robot does, e.g. 'wave the right hand'."""
    then: str | None = None
    """A second prompt, switched to at --at seconds."""
    at: float | None = None
    """Seconds at which --then takes over."""
    seconds: float = 4.0
    """Length of the clip."""
    guidance: float = 2.5
    """Classifier-free guidance scale (0: unconditional, 1: conditional, > 1: stronger)."""
    sample_steps: int | None = None
    """DDIM steps (default: the run's)."""
    seed: int = 0
    fast_render: bool = False
    """No shadows or reflections (much faster with software OpenGL)."""
    width: int = 640
    height: int = 480


@dataclasses.dataclass(frozen=True, kw_only=True)
class Generate(PromptArgs):
    """Generate a kinematic motion clip (npz, optional video) from text with a text2motion run."""

    run: Path
    """text2motion run directory."""
    out: Path
    """Clip file to write (canonical npz: loads like any motion file)."""
    video: Path | None = None
    """Also render a kinematic preview (mp4, or .gif)."""
    json: bool = False
    """Print the summary as JSON."""


def run_train_text2motion(cmd: TrainText2Motion, embedder: Any = None) -> int:
    """Train; ``embedder`` (a ``TextEmbedder``) defaults to the project's text encoder."""
    from ghost_jax.conditioning.text2motion.model import Text2MotionConfig
    from ghost_jax.conditioning.text2motion.run import (
        Text2MotionRunConfig,
        default_embedder,
        train_text2motion,
    )
    from ghost_jax.conditioning.text2motion.train import T2MTrainConfig

    model = Text2MotionConfig(window=cmd.window, patch=cmd.patch, width=cmd.width,
                              depth=cmd.depth, heads=cmd.heads,
                              diffusion_steps=cmd.diffusion_steps, sample_steps=cmd.sample_steps,
                              max_prefix=cmd.max_prefix, overlap=cmd.overlap)
    model.check()  # before the text encoder loads
    train = T2MTrainConfig(batch_size=cmd.batch_size, learning_rate=cmd.learning_rate,
                           cond_drop=cmd.cond_drop, ema_decay=cmd.ema_decay,
                           steps_per_update=cmd.steps_per_update)
    cfg = Text2MotionRunConfig(latent_run=str(cmd.latent_run), captions=str(cmd.captions),
                               model=model, train=train, motions=cmd.motions,
                               motion_fps=cmd.fps, seed=cmd.seed, total_steps=cmd.steps,
                               checkpoint_every=cmd.checkpoint_every, max_minutes=cmd.minutes,
                               test_fold=cmd.test_fold, num_folds=cmd.num_folds,
                               split_seed=cmd.split_seed)
    embedder = default_embedder() if embedder is None else embedder
    train_text2motion(cfg, cmd.out, embedder, resume=cmd.resume)
    print(f"run directory: {cmd.out} (config.json, checkpoints/, metrics.csv, tb/)")
    return 0


def checked_prompt(text: str, flag: str, embedder: Any = None) -> str:
    """``text`` stripped; ``TextInputError`` naming ``flag`` when it is empty, and (given an
    embedder that counts tokens, as the MiniLM encoder does) ``PromptTooLong`` over
    ``MAX_PROMPT_TOKENS``."""
    from ghost_jax.conditioning.text.tokenize import TextInputError, validate_texts

    try:
        validate_texts([text])
        if hasattr(embedder, "check_prompt"):
            embedder.check_prompt(text, MAX_PROMPT_TOKENS)
    except TextInputError as err:
        raise type(err)(f"{flag}: {err}") from None
    return text.strip()


def checked_prompts(text: str, then: str | None, embedder: Any = None) -> list[str]:
    """The prompts of --text (and --then, when given), each through ``checked_prompt``."""
    flags = [("--text", text)] + ([("--then", then)] if then is not None else [])
    return [checked_prompt(t, flag, embedder) for flag, t in flags]


def prompt_lengths(cmd: Generate, fps: float) -> tuple[list[str], list[int]]:
    """The prompts (empty ones refused) and the control steps each covers; ValueError for bad
    flags."""
    prompts = checked_prompts(cmd.text, None)
    total = round(cmd.seconds * fps)
    if total < 4:
        raise ValueError(f"--seconds {cmd.seconds}: need at least 4 control steps")
    if (cmd.then is None) != (cmd.at is None):
        raise ValueError("--then and --at go together: the second prompt and when it starts")
    if cmd.then is None:
        return prompts, [total]
    prompts += checked_prompts(cmd.text, cmd.then)[1:]
    switch = round(cmd.at * fps)
    if not 0 < switch < total:
        raise ValueError(f"--at {cmd.at}: must lie inside the clip (0, {cmd.seconds}) s")
    return prompts, [switch, total - switch]


def render_clip(clip: Any, spec: Any, path: Path, width: int, height: int,
                fast: bool) -> tuple[Path, int]:
    """A kinematic preview of ``clip`` (its qpos posed frame by frame); (path, frames)."""
    import mujoco

    from ghost_jax.eval.video import OffscreenRenderer, write_video

    model = spec.mj_model()
    data = mujoco.MjData(model)
    renderer = OffscreenRenderer(model, width, height, fast=fast)
    frames = []
    try:
        for q in clip.qpos():
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            frames.append(renderer.render(data))
    finally:
        renderer.close()
    return write_video(frames, path, clip.fps), len(frames)


def summary_lines(summary: dict) -> list[str]:
    lines = [f"wrote {summary['clip']}: {summary['frames']} frames at {summary['fps']:g} fps "
             f"({summary['seconds']:.2f} s), prompts {json.dumps(summary['prompts'])}",
             f"joint jerk inside the clip: median {summary['jerk_median']:.1f} rad/s^3, "
             f"peak {summary['jerk_peak']:.1f}"]
    for j in summary["switches"]:
        lines.append(f"switch at {j['switch_frame'] / summary['fps']:.2f} s: peak jerk "
                     f"{j['switch_peak']:.1f} rad/s^3 around it vs {j['within_peak']:.1f} peak "
                     f"(median {j['within_median']:.1f}) within one prompt")
    if summary.get("video"):
        lines.append(f"wrote {summary['video']} (kinematic preview)")
    return lines


def run_generate(cmd: Generate, embedder: Any = None) -> int:
    """Generate; ``embedder`` defaults to the project's text encoder."""
    import jax

    from ghost_jax.conditioning.text2motion.run import (
        default_embedder,
        generate,
        load_text2motion_run,
    )
    from ghost_jax.motion.formats import save_canonical
    from ghost_jax.motion.kinematics import jerk_norm
    from ghost_jax.robots import load_robot
    from ghost_jax.runs import expect_kind

    checked_prompts(cmd.text, cmd.then)  # empty prompts: before anything loads
    fps = float(expect_kind(cmd.run, "text2motion")["fps"])
    prompts, lengths = prompt_lengths(cmd, fps)
    if cmd.guidance < 0:
        raise ValueError(f"--guidance {cmd.guidance}: must be >= 0")
    embedder = default_embedder() if embedder is None else embedder
    checked_prompts(cmd.text, cmd.then, embedder)  # the encoder's token limit
    run = load_text2motion_run(cmd.run)
    out = generate(run, embedder, prompts, lengths, jax.random.PRNGKey(cmd.seed), cmd.guidance,
                   cmd.sample_steps, name=cmd.out.name.split(".")[0])
    spec = load_robot(run.latent_config["robot"])
    path = save_canonical(out.clip, cmd.out, spec)
    jerk = jerk_norm(out.clip.joint_pos, out.clip.fps)
    summary = {"clip": str(path), "frames": out.clip.num_frames, "fps": out.clip.fps,
               "seconds": out.clip.num_frames / out.clip.fps, "prompts": prompts,
               "jerk_median": float(np.median(jerk)), "jerk_peak": float(jerk.max()),
               "switches": out.jerk, "video": None}
    if cmd.video is not None:
        from ghost_jax.eval.video import NoGLBackend

        try:
            summary["video"] = str(render_clip(out.clip, spec, cmd.video, cmd.width,
                                               cmd.height, cmd.fast_render)[0])
        except NoGLBackend as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    print(json.dumps(summary, indent=1) if cmd.json else "\n".join(summary_lines(summary)))
    return 0


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunText(PromptArgs):
    """Drive a student in CPU MuJoCo from motion latents generated from text."""

    student: Path
    """student.npz, or a student run directory (exported on the fly)."""
    generator: Path
    """text2motion run directory whose latent run the student was distilled with."""
    out: Path | None = None
    """Also save the generated kinematic clip (the student's reference) as npz."""
    video: Path | None = None
    """mp4 (or .gif) of the student with the generated motion as a translucent ghost."""
    fps: float | None = None
    ghost_offset: tuple[float, float, float] = (0.0, 1.0, 0.0)
    audio: Path | None = None
    """Music (wav, flac, ogg) as the style of a content + style student (needs --audio-run)."""
    audio_run: Path | None = None
    """Audio run directory (``ghost-jax train audio``) whose adapter makes the style latents."""
    alpha: float | None = None
    """Style strength in [0, 1] (0: content only; default: the student's)."""


def student_on_generated(pf: Any, generated: Any) -> Any:
    """A ``MujocoRunner`` of the student file ``pf`` whose reference is the generated clip and
    whose latents are the generated ones (not the clip re-encoded)."""
    from ghost_jax.eval import mujoco_sim

    latents = np.asarray(generated.latents, np.float32)
    if latents.shape[-1] != pf.latent_dim:
        raise ValueError(f"the generator makes {latents.shape[-1]}-d latents, the student "
                         f"reads {pf.latent_dim}-d ones")
    runner = mujoco_sim.MujocoRunner(pf, mujoco_sim.motion_library([generated.clip], pf.robot))
    if runner.lib.num_frames != latents.shape[0]:
        raise ValueError(f"reference has {runner.lib.num_frames} frames, {latents.shape[0]} "
                         "latents were generated")
    runner.latents = latents
    if runner.styled:  # without music the generated latents are their own style, as in DAgger
        runner.style_latents = latents
    return runner


def run_text(cmd: RunText, embedder: Any = None) -> int:
    """Generate latents, then play the student on them (with ``--audio``, the song's adapter
    latents as its style: ``cli.perform``); ``embedder`` as in ``run_generate``."""
    import jax

    from ghost_jax.cli import perform
    from ghost_jax.cli.export import resolve_policy
    from ghost_jax.conditioning.text2motion.run import (
        default_embedder,
        generate,
        load_text2motion_run,
    )
    from ghost_jax.export import StudentFile
    from ghost_jax.runs import expect_kind

    checked_prompts(cmd.text, cmd.then)
    perform.check_style_flags(cmd.audio, cmd.audio_run, cmd.alpha)
    gen_cmd = Generate(run=cmd.generator, text=cmd.text, out=Path("unused.npz"),
                       then=cmd.then, at=cmd.at, seconds=cmd.seconds)
    prompts, lengths = prompt_lengths(gen_cmd, float(expect_kind(cmd.generator,
                                                                 "text2motion")["fps"]))
    embedder = default_embedder() if embedder is None else embedder
    checked_prompts(cmd.text, cmd.then, embedder)
    pf = resolve_policy(cmd.student)
    if not isinstance(pf, StudentFile):
        raise ValueError(f"{cmd.student}: a teacher policy; --student needs a student (it acts "
                         "on latents)")
    perform.check_student_style(pf, cmd.student, cmd.audio, cmd.alpha)
    style = None
    if cmd.audio is not None:  # a bad song fails before the generator runs
        style = perform.song_style(cmd.audio_run, cmd.audio, sum(lengths), 1.0 / pf.control_dt,
                                   pf.arch.style_dim)
    run = load_text2motion_run(cmd.generator)
    source = pf.source.get("latent_run")
    if source and Path(source).resolve() != Path(run.cfg.latent_run).resolve():
        print(f"note: the student was distilled with latent run {source}, the generator makes "
              f"latents of {run.cfg.latent_run}", file=sys.stderr)
    out = generate(run, embedder, prompts, lengths, jax.random.PRNGKey(cmd.seed), cmd.guidance,
                   cmd.sample_steps, name="generated")
    if cmd.out is not None:
        from ghost_jax.motion.formats import save_canonical
        from ghost_jax.robots import load_robot

        print(f"wrote {save_canonical(out.clip, cmd.out, load_robot(pf.robot))}")
    runner = student_on_generated(pf, out)
    if style is not None:
        perform.set_style(runner, style.latents, cmd.alpha)
    elif cmd.alpha is not None:
        runner.alpha = cmd.alpha
    from ghost_jax.eval.dance import DanceRecorder

    steps = int(runner.lib.clip_length[0]) - 1
    dance = DanceRecorder() if style is not None else None
    if cmd.video is not None:
        from ghost_jax.eval.video import NoGLBackend, record

        try:
            path, frames, rec = record(runner, 0, cmd.video, steps, cmd.fps, cmd.width,
                                       cmd.height, cmd.ghost_offset, fast=cmd.fast_render,
                                       on_step=dance)
        except NoGLBackend as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(f"wrote {path} ({frames} frames)")
    else:
        rec = runner.rollout(0, steps, stop_on_done=False, on_step=dance)
    term = rec["termination"] > 0
    first = int(term.argmax()) + 1 if term.any() else None
    alive = slice(0, first or len(rec["done"]))
    mpkpe, mpjpe = rec["error/mpkpe"][alive].mean(), rec["error/mpjpe"][alive].mean()
    print(f"{' | '.join(prompts)}: {len(rec['done'])} steps, E_mpkpe {mpkpe:.3f} m, E_mpjpe "
          f"{mpjpe:.3f} rad" + (f" (to the termination at step {first}, {rec['cause']})"
                                if first else ", no termination"))
    if style is not None:
        print(perform.dance_line(dance.arrays(), first or len(rec["done"]), style))
    return 0

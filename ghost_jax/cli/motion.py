"""``ghost-jax motion ...``: inspect, convert, write, render and retarget motion clips."""

from __future__ import annotations

import dataclasses
import json
import sys
import warnings
from pathlib import Path
from typing import Annotated, Literal

import tyro

from ghost_jax.cli.retarget import Retarget, run_retarget
from ghost_jax.motion.clip import MotionClip
from ghost_jax.robots import load_robot


@dataclasses.dataclass(frozen=True)
class Inspect:
    """Frames, fps, duration, joint-limit violations and root height range of motion files."""

    paths: Annotated[tuple[Path, ...], tyro.conf.Positional]
    fps: float | None = None
    """Frame rate of inputs that do not carry one (G1 CSVs)."""
    json: bool = False
    """Print a JSON list, one record per clip, instead of a table."""
    robot: str = "g1"


@dataclasses.dataclass(frozen=True)
class Convert:
    """Convert any supported motion file to the canonical npz, resampled to ``--fps``."""

    src: Annotated[Path, tyro.conf.Positional]
    dst: Annotated[Path, tyro.conf.Positional]
    fps: float = 50.0
    """Frame rate of the written clip."""
    src_fps: float | None = None
    """Frame rate of the input, where the file does not carry one."""
    robot: str = "g1"


@dataclasses.dataclass(frozen=True)
class Builtin:
    """Write the built-in motion set as canonical npz files (one per clip)."""

    out: Path
    robot: str = "g1"


@dataclasses.dataclass(frozen=True)
class Sheet:
    """Render a clip's poses every ``--every`` seconds into one PNG contact sheet (needs an
    OpenGL backend: EGL, OSMesa or a display)."""

    clip: Annotated[str, tyro.conf.Positional]
    """A motion file, or a built-in clip name (``squat``, ...)."""
    out: Path = Path("sheet.png")
    every: float = 0.5
    """Seconds between tiles."""
    start: float = 0.0
    """First tile time (s)."""
    end: float | None = None
    """Last tile time (s); default: the clip's end."""
    columns: int = 10
    tile: int = 160
    """Tile width and height (px)."""
    fps: float | None = None
    """Frame rate of inputs that do not carry one (G1 CSVs)."""
    robot: str = "g1"


@dataclasses.dataclass(frozen=True)
class Split:
    """Print the motion files of one part of a shipped split (one path per line), e.g.
    ``--motions $(ghost-jax motion split g1_moves --root DATA/g1_moves)``."""

    name: Annotated[str, tyro.conf.Positional]
    """A shipped split (ghost_jax/data/splits/NAME.json)."""
    root: Path
    """The dataset folder that holds the split's <category>/<stem> files."""
    part: Literal["train", "heldout"] = "train"


MotionCommand = (
    Annotated[Inspect, tyro.conf.subcommand("inspect")]
    | Annotated[Convert, tyro.conf.subcommand("convert")]
    | Annotated[Builtin, tyro.conf.subcommand("builtin")]
    | Annotated[Sheet, tyro.conf.subcommand("sheet")]
    | Annotated[Retarget, tyro.conf.subcommand("retarget")]
    | Annotated[Split, tyro.conf.subcommand("split")]
)


def clip_record(clip: MotionClip, spec) -> dict:
    """A JSON-ready summary of one clip."""
    from ghost_jax.motion.validate import joint_limit_report, root_height_range

    lo, hi = root_height_range(clip)
    return {
        "name": clip.name,
        "source": clip.source,
        "frames": clip.num_frames,
        "fps": clip.fps,
        "duration_s": round(clip.duration, 4),
        "root_height_min": round(lo, 4),
        "root_height_max": round(hi, 4),
        "joint_limit_violations": joint_limit_report(clip, spec),
        "text": clip.text,
    }


def run(cmd: Inspect | Convert | Builtin | Sheet | Retarget | Split) -> int:
    if isinstance(cmd, Retarget):
        return run_retarget(cmd)
    if isinstance(cmd, Split):
        from ghost_jax.motion.splits import load_split, split_paths

        print("\n".join(str(p) for p in split_paths(load_split(cmd.name), cmd.root, cmd.part)))
        return 0
    spec = load_robot(cmd.robot)
    if isinstance(cmd, Inspect):
        return _inspect(cmd, spec)
    if isinstance(cmd, Sheet):
        return _sheet(cmd, spec)
    if isinstance(cmd, Convert):
        from ghost_jax.motion.formats import load_motion, save_canonical
        from ghost_jax.motion.kinematics import resample

        clip = resample(load_motion(cmd.src, spec, default_fps=cmd.src_fps), cmd.fps)
        path = save_canonical(clip, cmd.dst, spec)
        print(f"wrote {path}: {clip.num_frames} frames at {clip.fps:g} fps")
        return 0
    from ghost_jax.motion.builtin import builtin_clips
    from ghost_jax.motion.formats import save_canonical

    cmd.out.mkdir(parents=True, exist_ok=True)
    for clip in builtin_clips(spec):
        path = save_canonical(clip, cmd.out / f"{clip.name}.npz", spec)
        print(f"wrote {path}: {clip.num_frames} frames, '{clip.text}'")
    return 0


def _inspect(cmd: Inspect, spec) -> int:
    from ghost_jax.motion.formats import load_motion

    records = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for path in cmd.paths:
            records.append(clip_record(load_motion(path, spec, default_fps=cmd.fps), spec))
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    if cmd.json:
        print(json.dumps(records, indent=1))
        return 0
    header = f"{'clip':32s} {'frames':>7s} {'fps':>6s} {'dur s':>7s} {'root z':>13s}  limits"
    print(header)
    for r in records:
        z = f"{r['root_height_min']:.3f}-{r['root_height_max']:.3f}"
        viol = ", ".join(f"{v['joint']}({v['frames_violating']})"
                         for v in r["joint_limit_violations"]) or "ok"
        print(f"{r['name'][:32]:32s} {r['frames']:7d} {r['fps']:6.1f} {r['duration_s']:7.2f} "
              f"{z:>13s}  {viol}")
    print(f"{len(records)} clip(s), {sum(r['frames'] for r in records)} frames")
    return 0


def _sheet(cmd: Sheet, spec) -> int:
    from ghost_jax.eval.contact_sheet import contact_sheet
    from ghost_jax.eval.video import NoGLBackend
    from ghost_jax.motion.library import load_clips

    (clip,) = load_clips(spec, [cmd.clip], fps=cmd.fps)
    try:
        image = contact_sheet(clip, spec, every=cmd.every, columns=cmd.columns, tile=cmd.tile,
                              start_s=cmd.start, end_s=cmd.end)
    except NoGLBackend as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    cmd.out.parent.mkdir(parents=True, exist_ok=True)
    image.save(cmd.out)
    print(f"wrote {cmd.out}: {image.width}x{image.height} px, {clip.name} "
          f"({clip.duration:.2f} s) every {cmd.every:g} s")
    return 0

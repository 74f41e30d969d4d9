"""The ``ghost-jax`` console script: one tyro CLI over the project's subcommands.

``ghost-jax --help`` (or ``ghost-jax GROUP --help``) lists every command with its purpose, the
grouped ones (``train teacher``, ``bench env``, ...) included; a missing or unknown command
prints the same table on stderr with exit code 2.

A command whose optional dependencies are missing (the ``text`` extra and the MiniLM weights
for the text commands) prints one ``error: ...`` line naming what to install, exit code 2.

Bad input (a malformed motion file, a wrong joint count, an unsafe pickle, a bad config) ends
with a one-line ``error: ...`` on stderr and exit code 2; nothing is written in that case.
Training that stops on non-finite parameters, or a run none of whose checkpoints is usable,
ends the same way with exit code 1 (the newest good checkpoint is kept); Ctrl-C saves the last
finished update, prints ``interrupted`` and exits with 130.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from typing import Annotated

import tyro

# MJX prints a "Failed to import warp" notice on import; ghost_jax.envs.physics imports it with
# stdout silenced. It comes first so that no subcommand's import chain (brax, nets, student)
# imports MJX loudly and stdout stays clean for --json output.
import ghost_jax.envs.physics  # noqa: F401
from ghost_jax.cli import (
    audio,
    export,
    fld,
    motion,
    skills,
    skills_play,
    student,
    text2motion,
    text_eval,
    train,
)
from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.robots.spec import RobotSpecError
from ghost_jax.runs import NonFiniteParams, UnusableCheckpoints


@dataclasses.dataclass(frozen=True)
class Motion:
    """Inspect, convert, generate, render and retarget motion clips."""

    cmd: Annotated[motion.MotionCommand, tyro.conf.arg(name="")]


@dataclasses.dataclass(frozen=True)
class Audio:
    """Audio features, synthetic paired music, and audio-run evaluation."""

    cmd: Annotated[audio.AudioCommand, tyro.conf.arg(name="")]


SUBCOMMANDS = {"motion": Motion, "audio": Audio, "eval": train.Eval, "export": export.Export,
               "play": export.Play, "generate": text2motion.Generate, "run": text2motion.RunText}
# Groups whose members each have their own dataclass: NAME MEMBER [ARGS...].
GROUPS = {
    "train": {"teacher": (train.TrainTeacher, train.run_train),
              "sweep": (train.TrainSweep, train.run_train_sweep),
              "latent": (student.TrainLatent, student.run_train_latent),
              "student": (student.TrainStudent, student.run_train_student),
              "fld": (fld.TrainFLD, fld.run_train_fld),
              "audio": (audio.TrainAudio, audio.run_train_audio),
              "text2motion": (text2motion.TrainText2Motion, text2motion.run_train_text2motion),
              "text-evaluator": (text_eval.TrainTextEvaluator,
                                 text_eval.run_train_text_evaluator),
              "skills": (skills.TrainSkills, skills.run_train_skills),
              "hlc": (skills.TrainHlc, skills.run_train_hlc)},
    "student": {"eval": (student.EvalStudent, student.run_eval_student)},
    "fld": {"inspect": (fld.FLDInspect, fld.run_fld_inspect),
            "sample": (fld.FLDSample, fld.run_fld_sample)},
    "skills": {"export": (skills_play.SkillsExport, skills_play.run_skills_export),
               "play": (skills_play.SkillsPlay, skills_play.run_skills_play),
               "eval": (skills_play.SkillsEval, skills_play.run_skills_eval)},
}


def _eval_text2motion(cmd: text_eval.EvalText2Motion) -> int:
    from ghost_jax.conditioning.text2motion.evaluator_adapter import load_generator

    return text_eval.run_eval_text2motion(cmd, load_generator=load_generator)


# ``eval MEMBER`` commands beside the plain ``eval`` (which takes a teacher run's flags).
EVAL_MEMBERS = {"text2motion": (text_eval.EvalText2Motion, _eval_text2motion)}
# Benchmarks live in experiments/ (not in the package); their own parsers take the arguments.
BENCHMARKS = {
    "env": ("experiments.bench_env", "Env and physics steps/s against MuJoCo Playground's G1."),
    "ppo": ("experiments.bench_ppo", "PPO training steps/s against Brax PPO on the same env."),
    "student": ("experiments.bench_student", "Student action latency for 1, 2, 4 DDIM steps."),
    "text": ("experiments.bench_text", "Text encoder latency; with --t2m-run, text -> first "
             "student action (tokenise, encode, generate, act), batch 1."),
}
HELP_FLAGS = ("-h", "--help")

USER_ERRORS = (MotionFormatError, RobotSpecError, FileNotFoundError, ValueError, KeyError)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in HELP_FLAGS:
        return _usage(_commands(), asked=bool(argv))
    if argv[0] not in (*SUBCOMMANDS, *GROUPS, "bench"):
        print(f"error: unknown command '{argv[0]}'", file=sys.stderr)
        return _usage(_commands(), asked=False)
    if argv[0] == "bench":
        return _bench(argv[1:])
    try:
        if argv[0] in GROUPS:
            return _group(argv[0], argv[1:])
        if argv[0] == "eval" and argv[1:2] and argv[1] in EVAL_MEMBERS:
            cls, run = EVAL_MEMBERS[argv[1]]
            return run(tyro.cli(cls, args=argv[2:], prog=f"ghost-jax eval {argv[1]}"))
        if argv[0] == "eval" and export.wants_mujoco(argv[1:]):
            return export.run_eval_argv(argv[1:])  # sim-to-sim in CPU MuJoCo
        cmd = tyro.extras.subcommand_cli_from_dict(
            SUBCOMMANDS, args=argv, prog="ghost-jax",
            config=(tyro.conf.OmitSubcommandPrefixes,),
        )
        if isinstance(cmd, Motion):
            return motion.run(cmd.cmd)
        if isinstance(cmd, Audio):
            return audio.run(cmd.cmd)
        if isinstance(cmd, export.Export | export.Play):
            return export.run(cmd)
        if isinstance(cmd, text2motion.Generate):
            return text2motion.run_generate(cmd)
        if isinstance(cmd, text2motion.RunText):
            return text2motion.run_text(cmd)
        return train.run_eval(cmd)
    except USER_ERRORS as err:
        return _error(err, 2)
    except ImportError as err:  # an optional extra (``text``: tokenizers, weights) is missing
        return _error(err, 2)
    except (NonFiniteParams, UnusableCheckpoints) as err:  # the run's newest good state is kept
        return _error(err, 1)
    except KeyboardInterrupt:  # a training loop has saved its last finished update
        print("interrupted", file=sys.stderr)
        return 130


def _error(err: BaseException, code: int) -> int:
    """One line on stderr (the message's first), and ``code``."""
    text = str(err).strip()
    print(f"error: {text.splitlines()[0] if text else type(err).__name__}", file=sys.stderr)
    return code


def _commands() -> list[tuple[str, str]]:
    """(command, one-line purpose) of every command, groups and benchmarks included."""
    def purpose(cls: type) -> str:
        return (cls.__doc__ or "").strip().splitlines()[0]

    rows = [(name, purpose(cls)) for name, cls in SUBCOMMANDS.items()]
    rows += [(f"{group} {member}", purpose(cls))
             for group, members in GROUPS.items() for member, (cls, _) in members.items()]
    rows += [(f"eval {member}", purpose(cls)) for member, (cls, _) in EVAL_MEMBERS.items()]
    rows += [(f"bench {name}", what) for name, (_, what) in BENCHMARKS.items()]
    return rows


def _usage(rows: list[tuple[str, str]], asked: bool, prefix: str = "") -> int:
    """Print the command table of ``rows``: on stdout with code 0 when help was ``asked``
    for, else on stderr with code 2 (a command or its member was missing or unknown)."""
    width = max(len(name) for name, _ in rows)
    lines = [f"usage: ghost-jax {prefix or 'COMMAND '}[ARGS...]", "", "commands:"]
    lines += [f"  {name:<{width}}  {what}" for name, what in rows]
    lines += ["", "`ghost-jax COMMAND --help` lists a command's arguments."]
    print("\n".join(lines), file=sys.stdout if asked else sys.stderr)
    return 0 if asked else 2


def _members(group: str, argv: list[str]) -> int | None:
    """None when ``argv`` starts with a member of ``group``; else print the group's table
    (help asked for: code 0; member missing or unknown: code 2) and return the code."""
    names = BENCHMARKS if group == "bench" else GROUPS[group]
    first = argv[0] if argv else None
    if first in names:
        return None
    if first is not None and first not in HELP_FLAGS:
        print(f"error: unknown command '{group} {first}'", file=sys.stderr)
    rows = [row for row in _commands() if row[0].startswith(group + " ")]
    return _usage(rows, asked=first in HELP_FLAGS, prefix=f"{group} {{{','.join(names)}}} ")


def _group(name: str, argv: list[str]) -> int:
    members = GROUPS[name]
    if (code := _members(name, argv)) is not None:
        return code
    cls, run = members[argv[0]]
    return run(tyro.cli(cls, args=argv[1:], prog=f"ghost-jax {name} {argv[0]}"))


def _bench(argv: list[str]) -> int:
    """``ghost-jax bench NAME [ARGS...]``: run ``experiments/bench_NAME.py`` with ARGS."""
    import importlib

    if (code := _members("bench", argv)) is not None:
        return code
    try:
        module = importlib.import_module(BENCHMARKS[argv[0]][0])
    except ModuleNotFoundError as err:
        print(f"error: {err}: run from a source checkout (pip install -e .)", file=sys.stderr)
        return 2
    result = module.main(argv[1:])
    return result if isinstance(result, int) else 0  # some benchmarks return their record


if __name__ == "__main__":
    sys.exit(main())

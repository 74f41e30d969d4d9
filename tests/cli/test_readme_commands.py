"""Every ``ghost-jax ...`` command quoted in README.md parses with the CLI it documents.

Command lines in fenced code blocks are parsed in full, as ``ghost-jax`` would parse them
(tyro over the commands' dataclasses, nothing run); inline code spans (``ghost-jax eval
--json`` in prose) are often partial, so they are held to less: the command exists and each
``--flag`` they name is in its ``--help``. Placeholders (``RUN``, ``PATH...``, ``--fps F``,
``[--json]``, ``--kind diffusion|mlp``) are filled in before parsing. A failure names the
README line and says what the parser said, so README and CLI cannot drift apart unseen.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import itertools
import re
import shlex
from pathlib import Path

import pytest
import tyro

from ghost_jax.cli import export, main

README = Path(__file__).resolve().parents[2] / "README.md"
# Numeric placeholders (a flag's value); any other upper-case word (RUN, SRC, DIR) is a path.
NUMBERS = {"F": "60", "N": "2", "K": "4", "M": "4", "S": "0.5", "E": "5", "σ": "0.1"}


def readme_commands(text: str) -> list[tuple[int, str, bool]]:
    """(line number, command, from a fenced block) of every ``ghost-jax ...`` in ``text``.

    Fenced lines ending in ``\\`` continue on the next; ``A && B`` gives both commands, and so
    does ``A $(B)`` (B's output read as a path); shell comments and leading ``VAR=value``
    assignments are dropped.
    """
    found: list[tuple[int, str, bool]] = []
    fenced, pending, start = False, "", 0
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced:
            pending, start = pending + line, start or number
            if pending.endswith("\\"):
                pending = pending[:-1] + " "
                continue
            # a command substitution is a command of its own; its output stands in as a path
            inner = re.findall(r"\$\(([^()]*)\)", pending)
            pending = re.sub(r"\$\(([^()]*)\)", "x", pending)
            for part in [*re.split(r"\s(?:&&|;)\s", pending), *inner]:
                words = shlex.split(part, comments=True)
                while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):
                    words = words[1:]
                if words and words[0] == "ghost-jax":
                    found.append((start, shlex.join(words), True))
            pending, start = "", 0
        else:
            found += [(number, m, False) for m in re.findall(r"`(ghost-jax[^`]*)`", line)]
    return found


def fill_placeholders(command: str) -> list[list[str]]:
    """The argument lists (after ``ghost-jax``) a documented command stands for: one per
    combination of ``a|b`` alternatives, placeholders replaced by values of their kind."""
    words = []
    for w in shlex.split(command)[1:]:
        if w.startswith("[-"):
            w = w[1:]
        if w.endswith("]") and "[" not in w:
            w = w[:-1]
        w = "x" if w == "..." else w.removesuffix("...")
        words.append([NUMBERS.get(w, w)] if w.startswith("-") or "|" not in w
                     else w.split("|"))
    return [list(choice) for choice in itertools.product(*words)]


def parse(argv: list[str]):
    """What ``main.main(argv)`` would build from ``argv``, without running it (its dispatch:
    groups, ``eval --sim mujoco``, benchmarks, the other commands). Bad arguments: SystemExit."""
    if not argv or argv[0] in main.HELP_FLAGS:
        raise SystemExit(main.main(argv))  # the command table
    if argv[0] in main.GROUPS:
        members = main.GROUPS[argv[0]]
        if len(argv) < 2 or argv[1] not in members:
            raise SystemExit(f"no command '{' '.join(argv[:2])}'")
        cls, _ = members[argv[1]]
        return tyro.cli(cls, args=argv[2:], prog=f"ghost-jax {argv[0]} {argv[1]}")
    if argv[0] == "bench":
        if len(argv) < 2 or argv[1] not in main.BENCHMARKS:
            raise SystemExit(f"no benchmark '{' '.join(argv[:2])}'")
        return importlib.import_module(main.BENCHMARKS[argv[1]][0]).parse_args(argv[2:])
    if argv[0] == "eval" and argv[1:2] and argv[1] in main.EVAL_MEMBERS:
        cls, _ = main.EVAL_MEMBERS[argv[1]]
        return tyro.cli(cls, args=argv[2:], prog=f"ghost-jax eval {argv[1]}")
    if argv[0] == "eval" and export.wants_mujoco(argv[1:]):
        return tyro.cli(export.SimEval, args=argv[1:], prog="ghost-jax eval")
    if argv[0] not in main.SUBCOMMANDS:
        raise SystemExit(f"no command '{argv[0]}'")
    return tyro.extras.subcommand_cli_from_dict(main.SUBCOMMANDS, args=argv, prog="ghost-jax",
                                                config=(tyro.conf.OmitSubcommandPrefixes,))


def _parse_or_explain(argv: list[str], help_: bool = False) -> tuple[bool, str]:
    """(whether ``argv`` (+ ``--help``) parses, what the parser printed); help exits 0."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        try:
            parse([*argv, "--help"] if help_ else argv)
        except SystemExit as stop:
            code = stop.code
            return code == 0, f"{out.getvalue()}{code if isinstance(code, str) else ''}"
    return True, out.getvalue()


COMMANDS = readme_commands(README.read_text())


def test_the_readme_quotes_commands_of_every_kind():
    """Non-vacuity: the extraction finds the README's commands, fenced and inline."""
    fenced = [c for _, c, f in COMMANDS if f]
    assert len(fenced) >= 10 and len(COMMANDS) > len(fenced)
    assert any(c.startswith("ghost-jax train sweep --out runs/sweep --grid") and "--seeds 2" in c
               and "--num-envs 1024" in c for c in fenced)  # a continued line, joined
    assert any(c.startswith("ghost-jax play runs/teacher --motion squat") for c in fenced)


@pytest.mark.parametrize(("line", "command", "fenced"), COMMANDS,
                         ids=[f"README.md:{n}" for n, _, _ in COMMANDS])
def test_readme_command_parses(line, command, fenced):
    if command.split()[1:2] == ["COMMAND"]:  # the generic form, "ghost-jax COMMAND --help"
        return
    for argv in fill_placeholders(command):
        if fenced:
            ok, said = _parse_or_explain(argv)
            assert ok, f"README.md:{line}: `{command}` does not parse:\n{said}"
            continue
        # Inline: the command exists and knows every flag named.
        head = list(itertools.takewhile(lambda w: not w.startswith("-"), argv))
        wanted = head + (["--sim", "mujoco"] if export.wants_mujoco(argv) else [])
        ok, said = _parse_or_explain(wanted, help_=True)
        flags = [w.split("=", 1)[0] for w in argv if w.startswith("--")]
        unknown = [f for f in flags if not re.search(rf"(?<![\w-]){re.escape(f)}(?![\w-])", said)]
        assert ok and "usage" in said.lower() and not unknown, (
            f"README.md:{line}: `{command}`: {'flags ' + str(unknown) if unknown else 'command'}"
            f" not in `ghost-jax {' '.join(wanted)} --help`:\n{said}")


@pytest.mark.parametrize(("argv", "words"), [
    (["eval", "runs/x", "--noise", "0.1"], "--noise"),  # only `student eval` has it
    (["motion", "convert", "a.csv", "b.npz", "--src", "60"], "--src"),
    (["train", "teachr", "--out", "x"], "teachr"),
])
def test_a_command_the_cli_lacks_is_refused(argv, words):
    """Non-vacuity: the parser used above refuses what ``ghost-jax`` refuses."""
    ok, said = _parse_or_explain(argv)
    assert not ok and words in said

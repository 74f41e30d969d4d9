"""The console script: its import prints nothing (``--json`` output on stdout stays parseable),
and its help lists every command."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ghost_jax.cli.main import main


def test_importing_the_cli_keeps_stdout_clean():
    # MJX prints a "Failed to import warp" notice to stdout when imported without its
    # silencing wrapper; any subcommand's import chain (brax, nets, student) may import it.
    out = subprocess.run([sys.executable, "-c", "import ghost_jax.cli.main"],
                         capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout == ""


@pytest.mark.parametrize(
    ("argv", "code", "listed", "unlisted"),
    [
        (["--help"], 0, ["train teacher", "student eval", "bench env", "play"], []),
        ([], 2, ["train teacher", "motion", "bench ppo"], []),
        (["train", "-h"], 0, ["train teacher", "train latent", "train student"], ["bench env"]),
        (["bench"], 2, ["bench env", "bench ppo", "bench student"], ["train teacher"]),
    ],
)
def test_help_lists_every_command(argv, code, listed, unlisted, capsys):
    assert main(argv) == code
    out = capsys.readouterr()
    text = out.out if code == 0 else out.err
    assert (out.err if code == 0 else out.out) == ""
    for name in listed:
        assert f"  {name} " in text
    for name in unlisted:
        assert name not in text


@pytest.mark.parametrize("argv", [["trian"], ["train", "teachr"], ["bench", "physics"]])
def test_unknown_command_names_itself(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[0] == f"error: unknown command '{' '.join(argv)}'"
    assert "usage: ghost-jax" in err

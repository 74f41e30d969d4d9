"""The console script's import prints nothing, so ``--json`` output on stdout stays parseable."""

from __future__ import annotations

import subprocess
import sys


def test_importing_the_cli_keeps_stdout_clean():
    # MJX prints a "Failed to import warp" notice to stdout when imported without its
    # silencing wrapper; any subcommand's import chain (brax, nets, student) may import it.
    out = subprocess.run([sys.executable, "-c", "import ghost_jax.cli.main"],
                         capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout == ""

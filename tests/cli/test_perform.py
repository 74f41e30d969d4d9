"""``run --audio/--audio-run/--alpha`` flags: refused before anything loads, and style flags
for a content-only student refused with what to do instead."""

from __future__ import annotations

import types
from pathlib import Path

import pytest
import tyro

from ghost_jax.cli.perform import StyleFlagError, check_student_style, check_style_flags
from ghost_jax.cli.text2motion import RunText, run_text


@pytest.mark.parametrize("flags, match", [
    (["--alpha", "1.5"], r"--alpha 1\.5: .* \[0, 1\]"),
    (["--alpha", "-0.1"], r"--alpha -0\.1"),
    (["--alpha", "nan"], r"--alpha nan"),
    (["--audio", "song.wav"], "--audio and --audio-run go together"),
    (["--audio-run", "runs/audio"], "--audio and --audio-run go together"),
])
def test_bad_style_flags_fail_before_anything_loads(tmp_path, flags, match):
    args = ["--text", "dance", "--student", str(tmp_path / "missing.npz"), "--generator",
            str(tmp_path / "missing_run"), *flags]
    with pytest.raises(StyleFlagError, match=match):
        run_text(tyro.cli(RunText, args=args), embedder=None)
    assert issubclass(StyleFlagError, ValueError)


def test_style_flags_need_a_styled_student():
    plain = types.SimpleNamespace(arch=types.SimpleNamespace(style_dim=0))
    styled = types.SimpleNamespace(arch=types.SimpleNamespace(style_dim=8))
    with pytest.raises(StyleFlagError, match=r"--audio and --alpha.*--style-source latent"):
        check_student_style(plain, Path("s.npz"), Path("song.wav"), 0.5)
    with pytest.raises(StyleFlagError, match="--alpha"):
        check_student_style(plain, Path("s.npz"), None, 0.5)
    check_student_style(plain, Path("s.npz"), None, None)  # a content-only run: fine
    check_student_style(styled, Path("s.npz"), Path("song.wav"), 0.0)
    check_style_flags(Path("song.wav"), Path("runs/audio"), 0.0)
    check_style_flags(None, None, 1.0)

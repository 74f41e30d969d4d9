"""``train text-evaluator`` then ``eval text2motion --run real`` on the built-in clips."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pytest
import tyro

from ghost_jax.cli.text_eval import (
    EvalText2Motion,
    TrainTextEvaluator,
    run_eval_text2motion,
    run_train_text_evaluator,
)
from ghost_jax.motion.builtin import BUILTIN_CLIPS, make_builtin_clip


def toy_embed(texts: list[str]) -> np.ndarray:
    """Deterministic stand-in for MiniLM: a fixed random vector per word, summed, unit norm."""
    out = np.zeros((len(texts), 384), np.float32)
    for i, text in enumerate(texts):
        for word in text.split():
            out[i] += np.random.default_rng(zlib.crc32(word.encode())).standard_normal(384)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


SEGMENTS = [(name, 0.0, duration, (text, f"the robot will {text}"), (f"please {text}",))
            for name, (duration, _, text) in BUILTIN_CLIPS.items()]


def test_train_then_eval_real_reference(tmp_path, capsys):
    ev_dir = tmp_path / "ev"
    train = tyro.cli(TrainTextEvaluator, args=[
        "--captions", "unused.json", "--out", str(ev_dir), "--num-folds", "2", "--steps", "10",
        "--batch-size", "8", "--embed-dim", "16",
        "--motion-width", "16", "--motion-layers", "1", "--eval-fps", "10", "--window-s", "1.0"])
    assert run_train_text_evaluator(train, embedder=toy_embed, segments=SEGMENTS) == 0
    config = json.loads((ev_dir / "config.json").read_text())
    assert config["kind"] == "text_evaluator" and len(config["split"]["test_clips"]) == 3
    assert not set(config["split"]["test_clips"]) & set(config["train_clips"])
    with pytest.raises(ValueError, match="already holds"):
        run_train_text_evaluator(train, embedder=toy_embed, segments=SEGMENTS)

    out = tmp_path / "real.json"
    cmd = tyro.cli(EvalText2Motion, args=[
        "--run", "real", "--evaluator", str(ev_dir), "--captions", "unused.json",
        "--out", str(out), "--samples-per-text", "2", "--num-boot", "5"])
    assert run_eval_text2motion(cmd, embedder=toy_embed, segments=SEGMENTS) == 0
    result = json.loads(out.read_text())
    assert result["data"]["test_clips"] == config["split"]["test_clips"]
    assert result["data"]["queries"] == 3 and result["data"]["generated"] == 6
    assert "R@1" in capsys.readouterr().out

    run_dir = tmp_path / "t2m"
    run_dir.mkdir()
    other = tyro.cli(EvalText2Motion, args=[
        "--run", str(run_dir), "--evaluator", str(ev_dir), "--captions", "x.json",
        "--samples-per-text", "2", "--num-boot", "5"])
    with pytest.raises(ValueError, match="no text-to-motion run loader"):
        run_eval_text2motion(other, embedder=toy_embed, segments=SEGMENTS)

    asked = []

    def load_generator(path, spec, fps):  # a "run" that always stands still
        def generate(texts, num_frames):
            asked.append((path, fps, len(texts), num_frames))
            return [make_builtin_clip(spec, "stand") for _ in texts]
        return generate

    assert run_eval_text2motion(other, load_generator, embedder=toy_embed,
                                segments=SEGMENTS) == 0
    assert asked == [(run_dir, 10.0, 6, 10)]
    stand = json.loads((run_dir / "eval_text2motion.json").read_text())
    assert stand["physics"]["generated"]["skate_speed"] == pytest.approx(0.0, abs=1e-6)
    assert stand["fid"]["value"] > 0.0

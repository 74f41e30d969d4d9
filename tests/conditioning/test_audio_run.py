"""Audio runs end to end on the built-in motions: synthetic pairs, a tiny adapter run directory,
--resume, reloading, re-evaluation, and the CLI's feature and synth commands."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import tyro

pytest.importorskip("librosa")

from ghost_jax.cli import audio as audio_cli
from ghost_jax.conditioning import MotionAETrainConfig
from ghost_jax.conditioning.audio.features import AudioFeatureConfig
from ghost_jax.conditioning.audio.run import (
    AudioRunConfig,
    evaluate_run,
    load_audio_run,
    split_clips,
    train_audio,
)
from ghost_jax.conditioning.audio.train import AdapterTrainConfig
from ghost_jax.conditioning.latent_run import LatentRunConfig, train_latent

CLIPS = ("wave_right", "step_in_place")  # the built-in clips with 2+ kinematic beats
QUIET = lambda *_: None  # noqa: E731


def _cfg(tmp, steps: int) -> AudioRunConfig:
    train = AdapterTrainConfig(steps=steps, steps_per_update=2, batch_size=8, window_s=2.0,
                               hop_s=1.0)
    return AudioRunConfig(width=16, layers=1, heads=2, train=train,
                          features=AudioFeatureConfig(n_mels=16, chroma=False),
                          held_out_fraction=0.5, cache_dir=str(tmp / "cache"))


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("audio")
    latent = tmp / "latent"
    train_latent(LatentRunConfig(latent_dim=8, window=4, hidden=(32,),
                                 train=MotionAETrainConfig(steps=4, batch_size=32)),
                 latent, log=QUIET)
    pairs = tmp / "pairs"
    assert audio_cli.run(tyro.cli(audio_cli.AudioCommand, args=[
        "synth", "--motions", *CLIPS, "--out", str(pairs), "--variants", "1",
        "--negatives", "shifted"])) == 0
    run = tmp / "run"
    _, state, result = train_audio(_cfg(tmp, 4), latent, pairs, run, log=QUIET)
    return tmp, latent, pairs, run, state, result


def test_split_clips_holds_out_whole_clips():
    train, held = split_clips(["a", "b", "c", "d", "e"], 0.2, seed=0)
    assert len(held) == 1 and sorted(train + held) == ["a", "b", "c", "d", "e"]
    assert split_clips(["a", "b", "c", "d", "e"], 0.2, seed=0) == (train, held)
    with pytest.raises(ValueError, match="held_out_fraction"):
        split_clips(["a", "b"], 1.0, seed=0)


def test_run_directory(made):
    _, _, _, run, state, result = made
    config = json.loads((run / "config.json").read_text())
    assert config["kind"] == "audio" and config["adapter"]["layers"] == 1
    assert len(config["held_out_clips"]) == 1
    assert sorted(config["train_clips"] + config["held_out_clips"]) == sorted(CLIPS)
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(r["iteration"]) for r in rows] == [2, 4]
    assert all(np.isfinite(float(r["loss"])) for r in rows)
    assert int(state.step) == 4 and (run / "checkpoints").is_dir()
    held = result["held_out"]
    assert held["clips"] == 1 and held["queries"] == held["gallery"] > 0
    assert held["chance@1"] == pytest.approx(1 / held["gallery"])
    assert 0.0 <= held["pos_beats_shifted"] <= 1.0
    assert json.loads((run / "retrieval.json").read_text()) == result


def test_resume_reload_and_reevaluate(made):
    tmp, latent, pairs, run, _, result = made
    with pytest.raises(ValueError, match="pass --resume"):
        train_audio(_cfg(tmp, 4), latent, pairs, run, log=QUIET)
    _, state, _ = train_audio(_cfg(tmp, 6), latent, pairs, run, resume=True, log=QUIET)
    assert int(state.step) == 6
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [int(r["iteration"]) for r in rows] == [2, 4, 6]
    adapter, loaded, _ = load_audio_run(run)
    assert int(loaded.step) == 6 and adapter.num_features == 16 + 3
    np.testing.assert_array_equal(np.asarray(loaded.params.stats.mean),
                                  np.asarray(state.params.stats.mean))
    again = evaluate_run(run, pairs, str(tmp / "cache"))
    assert again["step"] == 6 and again["held_out"]["gallery"] == result["held_out"]["gallery"]


def test_features_command(made, capsys):
    _, _, pairs, _, _, _ = made
    wav = next(pairs.glob("*_positive0.wav"))
    assert audio_cli.run(tyro.cli(audio_cli.AudioCommand, args=[
        "features", str(wav), "--json"])) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["features"] == 64 + 12 + 3 and record["fps"] == 50.0
    assert record["frames"] == 1 + round(record["duration_s"] * 22050) // 441

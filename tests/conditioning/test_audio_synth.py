"""Synthetic paired music: beats on the kinematic beats (designed and as librosa hears them),
negatives off them, the manifest, and the loader of the pairs folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

sf = pytest.importorskip("soundfile")
pytest.importorskip("librosa")

from ghost_jax.conditioning.audio.datasets import DatasetError, read_manifest, synth_pairs  # noqa: E402
from ghost_jax.conditioning.audio.features import AudioFeatureConfig, audio_features  # noqa: E402
from ghost_jax.conditioning.audio.synth import (  # noqa: E402
    TIMBRES,
    SynthConfig,
    negative_beats,
    render_music,
    synthesize_pairs,
    tone,
)
from ghost_jax.eval.beats import beat_alignment_score, motion_beats  # noqa: E402

FPS = 50.0


def _swing(period: float, seconds: float) -> np.ndarray:
    """(T, 2, 3) keypoints swinging with an uneven phase: irregular turning points (beats)."""
    t = np.arange(int(seconds * FPS)) / FPS
    phase = 2 * np.pi * (t / period + 0.15 * np.sin(2 * np.pi * t / 3.1))
    p = np.zeros((len(t), 2, 3))
    p[:, 0, 0] = np.sin(phase)
    p[:, 1, 2] = 0.3 * np.sin(phase)
    return p


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    out = tmp_path_factory.mktemp("pairs")
    clips = [("swing", "swing.npz", _swing(1.3, 8.0)), ("fast", "fast.npz", _swing(0.9, 6.0))]
    cfg = SynthConfig(variants=2, jitters_s=(0.0, 0.01))
    return out, synthesize_pairs(clips, FPS, out, cfg, motion_fps=FPS)


def test_manifest_records_every_file(pairs):
    out, manifest = pairs
    assert manifest == json.loads((out / "manifest.json").read_text())
    kinds = [(i["clip"], i["kind"], i["variant"]) for i in manifest["items"]]
    assert kinds == [(c, k, v) for c in ("swing", "fast") for k, v in
                     (("positive", 0), ("positive", 1), ("shifted", 0), ("shuffled", 0),
                      ("tempo", 0))]
    for item in manifest["items"]:
        assert (out / item["audio"]).is_file() and item["timbre"] in TIMBRES
        assert isinstance(item["seed"], int)
        audio, drawn = render_music(item["music_beats"], item["duration_s"], item["seed"])
        data, sr = sf.read(str(out / item["audio"]), dtype="float32")
        assert sr == 22050 and drawn["timbre"] == item["timbre"]
        np.testing.assert_allclose(data, audio, atol=1.0 / 2**15 + 1e-6)  # remade exactly


def test_positive_beats_are_the_kinematic_beats(pairs):
    _, manifest = pairs
    first = manifest["items"][0]
    beats = motion_beats(_swing(1.3, 8.0), FPS)
    np.testing.assert_allclose(first["motion_beats"], beats, atol=1e-4)
    np.testing.assert_allclose(first["music_beats"], beats, atol=1e-4)  # jitter 0
    by_kind = {i["kind"] + str(i["variant"]): i for i in manifest["items"] if i["clip"] == "swing"}
    bas = {k: beat_alignment_score(i["music_beats"], i["motion_beats"]) for k, i in
           by_kind.items()}
    assert bas["positive0"] == pytest.approx(1.0)
    assert bas["positive1"] > 0.8  # 10 ms jitter against sigma = 50 ms
    for neg in ("shifted0", "shuffled0", "tempo0"):
        assert bas[neg] < 0.5, (neg, bas[neg])


def test_librosa_hears_the_beats_where_they_were_put(pairs):
    out, manifest = pairs
    cfg = AudioFeatureConfig()
    scores = {}
    for item in manifest["items"][:3]:  # positive0, positive1, shifted0 of "swing"
        f = audio_features(out / item["audio"], cfg)
        onsets = f.onset_frames / f.fps
        scores[item["kind"] + str(item["variant"])] = beat_alignment_score(
            item["motion_beats"], onsets, over="music")
    # BAS over the motion's beats of librosa's onsets (hats between beats are onsets too)
    assert scores["positive0"] > 0.8 and scores["positive1"] > 0.8
    assert scores["shifted0"] < 0.3


def test_negative_beats():
    rng = np.random.default_rng(0)
    beats = np.array([1.0, 1.5, 2.2, 2.7, 3.5])
    shifted, info = negative_beats("shifted", beats, 5.0, rng)
    np.testing.assert_allclose(shifted, beats + 0.15)  # median interval 0.6 s, a quarter
    assert info["shift_s"] == pytest.approx(0.15)
    shuffled, _ = negative_beats("shuffled", beats, 5.0, rng)
    np.testing.assert_allclose(np.sort(np.diff(shuffled)), np.sort(np.diff(beats)))
    grid, info = negative_beats("tempo", beats, 5.0, rng)
    assert abs(info["bpm"] - 100.0) >= 25.0  # the clip: median interval 0.6 s = 100 BPM
    np.testing.assert_allclose(np.diff(grid), 60.0 / info["bpm"])
    with pytest.raises(ValueError, match=r"unknown negative kind"):
        negative_beats("late", beats, 5.0, rng)


@pytest.mark.parametrize("timbre", TIMBRES)
def test_tones(timbre):
    x = tone(timbre, 220.0, 0.3, 22050)
    assert x.shape == (6615,) and np.all(np.isfinite(x)) and 0.5 < np.max(np.abs(x)) <= 1.0


def test_synth_pairs_loader(pairs, tmp_path):
    out, _ = pairs
    pos = synth_pairs(out)
    assert [(p.name, p.kind) for p in pos] == [("swing", "positive")] * 2 + [
        ("fast", "positive")] * 2
    assert pos[0].music == out / "swing_positive0.wav" and str(pos[0].motion) == "swing.npz"
    assert len(synth_pairs(out, kinds=("shifted", "tempo"))) == 4
    with pytest.raises(DatasetError, match=r"no manifest.json"):
        read_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text("{")
    with pytest.raises(DatasetError, match=r"not valid JSON"):
        read_manifest(tmp_path)


def test_too_few_beats_is_refused(tmp_path):
    still = np.zeros((100, 2, 3))
    with pytest.raises(ValueError, match=r"still.npz: 0 kinematic beats"):
        synthesize_pairs([("still", "still.npz", still)], FPS, tmp_path)

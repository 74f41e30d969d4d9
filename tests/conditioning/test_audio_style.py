"""Music -> style latents per control step: the adapter's output on the song's first frames,
the song's beats inside the clip, and clear errors (too short, unreadable, other rates)."""

from __future__ import annotations

import numpy as np
import pytest

from ghost_jax.conditioning.audio.features import AudioError, AudioFeatureConfig, audio_features
from ghost_jax.conditioning.audio.run import load_audio_run
from ghost_jax.conditioning.audio.style import style_latents
from ghost_jax.testing.audio_run import untrained_audio_run

librosa = pytest.importorskip("librosa")
sf = pytest.importorskip("soundfile")

SR, L = 22050, 8


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    """A 3 s click track at 120 BPM (clicks from 0.5 s every 0.5 s) and an untrained audio run."""
    tmp = tmp_path_factory.mktemp("style")
    times = np.arange(0.5, 2.8, 0.5)
    y = librosa.clicks(times=times, sr=SR, length=3 * SR).astype(np.float32)
    sf.write(str(tmp / "song.wav"), y, SR)
    return tmp / "song.wav", untrained_audio_run(tmp / "audio_run", L)


def test_latents_are_the_adapters_on_the_first_steps(song):
    wav, run = song
    style = style_latents(run, wav, 100, 50.0)
    assert style.latents.shape == (100, L) and style.latents.dtype == np.float32
    assert np.all(np.isfinite(style.latents)) and float(style.latents.std()) > 1e-3
    adapter, state, config = load_audio_run(run)
    feats = audio_features(wav, AudioFeatureConfig(**config["features"]))
    want = np.asarray(adapter.encode(state.params, feats.features[:100]))
    np.testing.assert_allclose(style.latents, want, atol=1e-5)
    # beats inside the 2 s clip only; the clicks' spacing is found
    assert len(style.beat_times) >= 2 and style.beat_times.max() < 2.0
    np.testing.assert_allclose(np.diff(style.beat_times), 0.5, atol=0.03)
    assert style.fps == 50.0 and style.duration == pytest.approx(3.0, abs=0.01)


def test_bad_music_is_refused_clearly(song, tmp_path):
    wav, run = song
    with pytest.raises(AudioError, match="shorter than the clip"):
        style_latents(run, wav, 200, 50.0)  # 4 s of steps, 3 s of music
    with pytest.raises(AudioError, match="60"):
        style_latents(run, wav, 100, 60.0)
    with pytest.raises(FileNotFoundError, match="no such music file"):
        style_latents(run, tmp_path / "missing.wav", 100, 50.0)
    junk = tmp_path / "junk.wav"
    junk.write_text("not audio")
    with pytest.raises(AudioError, match=r"junk\.wav"):
        style_latents(run, junk, 100, 50.0)
    assert issubclass(AudioError, ValueError)

"""Audio features: shapes and frame alignment, a click track's tempo, formats, resampling,
the cache, and the refusals (unreadable, silent, too short, non-finite, bad sample rate)."""

from __future__ import annotations

import numpy as np
import pytest

librosa = pytest.importorskip("librosa")
sf = pytest.importorskip("soundfile")

from ghost_jax.conditioning.audio.features import (  # noqa: E402
    AudioError,
    AudioFeatureConfig,
    audio_features,
    cache_path,
    feature_slices,
    features_from_samples,
    load_audio,
)

SR = 22050


def _clicks(bpm: float, seconds: float = 10.0, sr: int = SR) -> np.ndarray:
    times = np.arange(0.5, seconds - 0.2, 60.0 / bpm)
    return librosa.clicks(times=times, sr=sr, length=int(seconds * sr)).astype(np.float32)


@pytest.fixture(scope="module")
def click120():
    return features_from_samples(_clicks(120.0), AudioFeatureConfig())


def test_shapes_and_layout(click120):
    cfg = AudioFeatureConfig()
    assert cfg.hop == 441  # 22050 / 50: one frame per control step
    n = 10 * SR
    assert click120.features.shape == (1 + n // cfg.hop, 64 + 12 + 3)
    assert click120.features.dtype == np.float32
    s = feature_slices(cfg)
    assert s["log_mel"] == slice(0, 64) and s["beat"] == slice(78, 79)
    onset = click120.features[:, s["onset_env"]][:, 0]
    np.testing.assert_array_equal(onset, click120.onset_env)
    assert onset.max() == pytest.approx(1.0) and onset.min() >= 0.0
    beats = np.flatnonzero(click120.features[:, s["beat"]][:, 0])
    np.testing.assert_array_equal(beats, click120.beat_frames)
    assert click120.features[:, s["log_mel"]].max() == pytest.approx(0.0)  # dB re the max


def test_click_track_tempo_and_beats(click120):
    # At 50 Hz, 120 BPM is a whole lag of 25 frames: the tempo comes back within 1 %, and the
    # beats sit on the clicks (every 0.5 s from 0.5 s) within one frame.
    assert click120.tempo == pytest.approx(120.0, rel=0.01)
    clicks = np.arange(0.5, 9.8, 0.5)
    d = np.min(np.abs(click120.beat_times[:, None] - clicks[None]), axis=1)
    assert np.all(d <= 0.02 + 1e-9)
    assert len(click120.beat_times) >= len(clicks) - 2


def test_click_track_at_100_bpm():
    f = features_from_samples(_clicks(100.0), AudioFeatureConfig(chroma=False, n_mels=32))
    assert f.features.shape[1] == 32 + 3
    assert f.tempo == pytest.approx(100.0, rel=0.01)  # lag 30 frames


@pytest.mark.parametrize("fmt", ["wav", "flac", "ogg"])
def test_formats_and_resampling(tmp_path, fmt):
    y = _clicks(120.0, 3.0, 44100)
    path = tmp_path / f"clicks.{fmt}"
    sf.write(str(path), np.stack([y, y], axis=1), 44100)  # stereo at 44.1 kHz
    x = load_audio(path)
    assert x.ndim == 1 and abs(len(x) - 3 * SR) <= 2
    f = audio_features(path)
    assert abs(f.features.shape[0] - (1 + 3 * SR // 441)) <= 1
    assert f.duration == pytest.approx(3.0, abs=1e-3)


def test_cache_by_content_and_settings(tmp_path):
    path = tmp_path / "a.wav"
    sf.write(str(path), _clicks(120.0, 2.0), SR)
    cache = tmp_path / "cache"
    cfg = AudioFeatureConfig(n_mels=16, chroma=False)
    first = audio_features(path, cfg, cache)
    written = cache_path(path, cfg, cache)
    assert written.is_file() and len(list(cache.iterdir())) == 1
    again = audio_features(path, cfg, cache)
    np.testing.assert_array_equal(first.features, again.features)
    assert again.tempo == first.tempo
    audio_features(path, AudioFeatureConfig(n_mels=20, chroma=False), cache)  # new settings
    assert len(list(cache.iterdir())) == 2
    sf.write(str(path), _clicks(100.0, 2.0), SR)  # new content, same name
    assert cache_path(path, cfg, cache) != written
    written.write_bytes(b"damaged")  # a damaged entry is recomputed
    np.testing.assert_array_equal(audio_features(path, cfg, cache).features.shape,
                                  first.features.shape)


def test_errors_name_the_file(tmp_path):
    with pytest.raises(AudioError, match=r"missing.wav: no such audio file"):
        load_audio(tmp_path / "missing.wav")
    junk = tmp_path / "junk.wav"
    junk.write_text("not audio")
    with pytest.raises(AudioError, match=r"junk.wav: not a readable audio file"):
        load_audio(junk)
    silent = tmp_path / "silent.wav"
    sf.write(str(silent), np.zeros(2 * SR, np.float32), SR)
    with pytest.raises(AudioError, match=r"silent.wav: silent"):
        load_audio(silent)
    short = tmp_path / "short.wav"
    sf.write(str(short), _clicks(120.0, 0.5), SR)
    with pytest.raises(AudioError, match=r"short.wav: 0.500 s of audio, need at least 1.0"):
        load_audio(short)
    nan = tmp_path / "nan.wav"
    y = _clicks(120.0, 2.0)
    y[100:110] = np.nan
    sf.write(str(nan), y, SR, subtype="FLOAT")
    with pytest.raises(AudioError, match=r"nan.wav: 10 non-finite samples"):
        load_audio(nan)
    ok = tmp_path / "ok.wav"
    sf.write(str(ok), _clicks(120.0, 2.0), SR)
    for bad in (0, -22050, 22051):
        with pytest.raises(AudioError, match=r"ok.wav: sample_rate"):
            load_audio(ok, AudioFeatureConfig(sample_rate=bad))
    with pytest.raises(AudioError, match=r"sample_rate must be a positive integer"):
        load_audio(ok, AudioFeatureConfig(sample_rate=22050.5))  # type: ignore[arg-type]
    assert issubclass(AudioError, ValueError)

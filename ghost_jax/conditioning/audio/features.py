"""Audio in: load a music file, resample, and compute dance-literature features at 50 Hz.

The features follow the AIST++/FACT/Bailando/EDGE "baseline" set (librosa), with a log-mel
spectrogram in place of MFCCs:

    log_mel (n_mels) | chroma (12, optional) | onset_env (1) | onset_peak (1) | beat (1)

* ``log_mel``: mel power spectrogram (``n_fft``, ``n_mels`` bands) in dB relative to the file's
  loudest bin, floored at -80 dB;
* ``chroma``: ``librosa.feature.chroma_stft`` of the same power spectrogram;
* ``onset_env``: ``librosa.onset.onset_strength`` of the log-mel, divided by its maximum;
* ``onset_peak`` / ``beat``: one-hot frames of ``librosa.onset.onset_detect`` and
  ``librosa.beat.beat_track`` (on that onset envelope).

Audio is mixed to mono and resampled to ``sample_rate`` (librosa's default resampler, soxr
"HQ"). The hop is ``sample_rate / fps`` samples (441 at 22.05 kHz and 50 Hz) with centred
frames, so feature frame t describes the instant t / fps s: the same instant as control step
t of a motion at the control rate. A file of n samples gives 1 + n // hop frames.

Features are cached per file: ``<cache_dir>/<sha256 of the file's bytes>_<sha256 of the
settings>.npz``, so changing either recomputes them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

CONTROL_FPS = 50.0
NUM_CHROMA = 12
_CACHE_VERSION = 1


class AudioError(ValueError):
    """An audio file cannot be used (unreadable, silent, too short, non-finite) or the settings
    asked of it are invalid; the message names the file."""


def _librosa():
    try:
        import librosa
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError(f"audio features need librosa and soundfile ({err}): "
                          "pip install 'ghost_jax[audio]'") from None
    return librosa


def _soundfile():
    try:
        import soundfile
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError(f"audio loading needs soundfile ({err}): "
                          "pip install 'ghost_jax[audio]'") from None
    return soundfile


@dataclasses.dataclass(frozen=True)
class AudioFeatureConfig:
    """Static settings of ``audio_features``.

    Attributes:
      sample_rate: audio is resampled to this (Hz); ``sample_rate / fps`` must be an integer.
      fps: feature frame rate (the 50 Hz control rate).
      n_fft: STFT window (samples).
      n_mels: mel bands.
      chroma: include the 12 chroma bins.
      top_db: log-mel floor below the loudest bin (dB).
      min_seconds: shorter files are refused.
      silence_dbfs: files whose peak is below this (dB full scale) are refused as silent.
    """

    sample_rate: int = 22050
    fps: float = CONTROL_FPS
    n_fft: int = 2048
    n_mels: int = 64
    chroma: bool = True
    top_db: float = 80.0
    min_seconds: float = 1.0
    silence_dbfs: float = -60.0

    @property
    def hop(self) -> int:
        """Samples per feature frame."""
        return round(self.sample_rate / self.fps)

    @property
    def num_features(self) -> int:
        """F = n_mels (+ 12) + 3."""
        return self.n_mels + (NUM_CHROMA if self.chroma else 0) + 3


def feature_slices(cfg: AudioFeatureConfig) -> dict[str, slice]:
    """Where each group sits in a feature vector (layout in the module docstring)."""
    sizes = {"log_mel": cfg.n_mels, "chroma": NUM_CHROMA if cfg.chroma else 0,
             "onset_env": 1, "onset_peak": 1, "beat": 1}
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = slice(start, start + size)
        start += size
    return out


class AudioFeatures(NamedTuple):
    """Features of one file at ``fps``.

    features: (T, F) float32 (``feature_slices``); onset_env: (T,) in [0, 1];
    beat_frames, onset_frames: (B,), (O,) int frame indices; tempo: BPM (librosa's estimate);
    duration: seconds of audio; fps: frame rate.
    """

    features: np.ndarray
    onset_env: np.ndarray
    beat_frames: np.ndarray
    onset_frames: np.ndarray
    tempo: float
    duration: float
    fps: float

    @property
    def beat_times(self) -> np.ndarray:
        """(B,) beat times in seconds."""
        return self.beat_frames / self.fps


def check_config(cfg: AudioFeatureConfig, where: str) -> None:
    """AudioError naming ``where`` unless ``cfg`` is usable."""
    sr = cfg.sample_rate
    if not isinstance(sr, int | np.integer) or isinstance(sr, bool) or sr <= 0:
        raise AudioError(f"{where}: sample_rate must be a positive integer (Hz), got {sr!r}")
    if cfg.fps <= 0 or abs(sr / cfg.fps - round(sr / cfg.fps)) > 1e-9:
        raise AudioError(f"{where}: sample_rate {sr} is not a whole number of samples per "
                         f"frame at {cfg.fps} fps (choose e.g. 22050 or 16000 at 50 fps)")
    if cfg.n_mels < 1 or cfg.n_fft < cfg.hop:
        raise AudioError(f"{where}: need n_mels >= 1 and n_fft >= hop ({cfg.hop}), got "
                         f"n_mels {cfg.n_mels}, n_fft {cfg.n_fft}")


def load_audio(path: str | Path, cfg: AudioFeatureConfig = AudioFeatureConfig()) -> np.ndarray:
    """(n,) float32 mono samples of a wav/flac/ogg file at ``cfg.sample_rate``.

    Raises ``AudioError`` (naming the file) when it is missing or unreadable, holds non-finite
    samples, is silent (peak below ``silence_dbfs``) or shorter than ``min_seconds``.
    """
    path = Path(path)
    check_config(cfg, str(path))
    if not path.is_file():
        raise AudioError(f"{path}: no such audio file")
    sf = _soundfile()
    try:
        data, sr = sf.read(str(path), dtype="float32", always_2d=True)  # (n, channels)
    except (sf.LibsndfileError, RuntimeError, TypeError) as err:
        raise AudioError(f"{path}: not a readable audio file "
                         f"({str(err).splitlines()[0][:120]})") from None
    return prepare_samples(data, int(sr), cfg, str(path))


def prepare_samples(data: np.ndarray, sr: int, cfg: AudioFeatureConfig,
                    where: str = "<samples>") -> np.ndarray:
    """Samples (n,) or (n, channels) at ``sr`` -> checked mono (n',) at ``cfg.sample_rate``."""
    check_config(cfg, where)
    if sr <= 0:
        raise AudioError(f"{where}: sample rate must be > 0, got {sr}")
    x = np.asarray(data, np.float32)
    x = x.mean(axis=1) if x.ndim == 2 else x.reshape(-1)
    if not np.all(np.isfinite(x)):
        raise AudioError(f"{where}: {int(np.sum(~np.isfinite(x)))} non-finite samples")
    if len(x) / sr < cfg.min_seconds:
        raise AudioError(f"{where}: {len(x) / sr:.3f} s of audio, need at least "
                         f"{cfg.min_seconds} s")
    peak = float(np.max(np.abs(x))) if len(x) else 0.0
    if peak <= 10.0 ** (cfg.silence_dbfs / 20.0):
        level = f"{20 * np.log10(peak):.1f} dBFS" if peak > 0 else "all zeros"
        raise AudioError(f"{where}: silent (peak {level}, threshold {cfg.silence_dbfs} dBFS)")
    if sr != cfg.sample_rate:
        x = _librosa().resample(x, orig_sr=sr, target_sr=cfg.sample_rate).astype(np.float32)
    return x


def features_from_samples(y: np.ndarray, cfg: AudioFeatureConfig = AudioFeatureConfig()
                          ) -> AudioFeatures:
    """Features of mono samples ``y (n,)`` already at ``cfg.sample_rate`` (module docstring)."""
    librosa = _librosa()
    sr, hop = cfg.sample_rate, cfg.hop
    power = np.abs(librosa.stft(y, n_fft=cfg.n_fft, hop_length=hop, center=True)) ** 2
    mel = librosa.feature.melspectrogram(S=power, sr=sr, n_mels=cfg.n_mels)
    log_mel = librosa.power_to_db(mel, ref=np.max, top_db=cfg.top_db)  # (n_mels, T)
    onset = librosa.onset.onset_strength(S=log_mel, sr=sr, hop_length=hop)
    onset = onset / max(float(onset.max()), 1e-8)
    onset_frames = librosa.onset.onset_detect(onset_envelope=onset, sr=sr, hop_length=hop)
    tempo, beat_frames = librosa.beat.beat_track(onset_envelope=onset, sr=sr, hop_length=hop)
    num_frames = log_mel.shape[1]
    groups = [log_mel.T]
    if cfg.chroma:
        groups.append(librosa.feature.chroma_stft(S=power, sr=sr).T)
    for frames in (None, onset_frames, beat_frames):
        col = onset[:, None] if frames is None else np.zeros((num_frames, 1))
        if frames is not None:
            col[np.asarray(frames, int)] = 1.0
        groups.append(col)
    feats = np.concatenate(groups, axis=1).astype(np.float32)
    return AudioFeatures(features=feats, onset_env=onset.astype(np.float32),
                         beat_frames=np.asarray(beat_frames, np.int64),
                         onset_frames=np.asarray(onset_frames, np.int64),
                         tempo=float(np.atleast_1d(tempo)[0]), duration=len(y) / sr,
                         fps=cfg.fps)


def _file_hash(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def cache_path(path: str | Path, cfg: AudioFeatureConfig, cache_dir: str | Path) -> Path:
    """Where the features of ``path`` under ``cfg`` are cached (content + settings hash)."""
    settings = json.dumps({**dataclasses.asdict(cfg), "version": _CACHE_VERSION},
                          sort_keys=True)
    tag = hashlib.sha256(settings.encode()).hexdigest()[:12]
    return Path(cache_dir) / f"{_file_hash(Path(path))[:24]}_{tag}.npz"


def audio_features(path: str | Path, cfg: AudioFeatureConfig = AudioFeatureConfig(),
                   cache_dir: str | Path | None = None) -> AudioFeatures:
    """Features of one audio file (module docstring), read from / written to ``cache_dir``.

    ``cache_dir`` None: computed every time. A damaged cache file is recomputed and replaced.
    """
    path = Path(path)
    cached = None
    if cache_dir is not None and path.is_file():
        cached = cache_path(path, cfg, cache_dir)
        if cached.is_file():
            try:
                with np.load(cached) as z:
                    return AudioFeatures(
                        features=z["features"], onset_env=z["onset_env"],
                        beat_frames=z["beat_frames"], onset_frames=z["onset_frames"],
                        tempo=float(z["tempo"]), duration=float(z["duration"]),
                        fps=float(z["fps"]))
            except (OSError, KeyError, ValueError):
                pass  # damaged: recompute below
    out = features_from_samples(load_audio(path, cfg), cfg)
    if cached is not None:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_name(f".{cached.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, **out._asdict())
        os.replace(tmp, cached)
    return out

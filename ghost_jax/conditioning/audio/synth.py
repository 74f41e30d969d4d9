"""Synthetic paired music: for each dance clip, music whose beats fall on its kinematic beats.

No paired music-dance set can be downloaded here, so pairs are made from the motions. For a
clip with kinematic beats b_1 < ... < b_n (``ghost_jax.eval.beats.motion_beats`` of its tracked
body positions at the control rate), one *positive* puts its beats at b_i + e_i, e_i ~ N(0,
jitter²) (a per-variant timing jitter of 0, 10 or 20 ms: a performer's looseness), and each
*negative* puts them where the motion has none:

* ``shifted``: b_i + Δ/4 with Δ the median inter-beat interval (a quarter beat late: not Δ/2,
  which would put the off-beat hats on the motion's beats);
* ``shuffled``: the inter-beat intervals in a random order from b_1 (same rhythm statistics);
* ``tempo``: a metronomic grid at a tempo at least 25 % away from the clip's (60/Δ BPM), at a
  random phase.

The music of a beat list is drums plus a harmonic line, all synthesised in NumPy:
kick (a 150 -> 45 Hz sine sweep) on even beats, snare (noise + 185 Hz tone) on odd beats, a
closed hat (high-passed noise) half-way between beats, and a line that changes note on every
beat (a random walk on a pentatonic scale in a random key), played by one of ``TIMBRES``
(sine, square, saw, FM bell, Karplus-Strong pluck), with a sustained bass note an octave
below. Every variant draws its own timbre, key, scale, levels and jitter from its seed; the
manifest (``manifest.json``) records each of them, the seed, the motion beats and the music
beats, so every file can be remade exactly.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ghost_jax.eval.beats import SMOOTH_S, motion_beats

TIMBRES = ("sine", "square", "saw", "fm", "pluck")
NEGATIVES = ("shifted", "shuffled", "tempo")
SCALES = {"major_pentatonic": (0, 2, 4, 7, 9), "minor_pentatonic": (0, 3, 5, 7, 10)}
MANIFEST = "manifest.json"
MANIFEST_VERSION = 1


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    """Settings of the synthetic pairs.

    Attributes:
      sample_rate: of the written wav files (Hz).
      variants: positives per clip (each its own timbre, key and jitter).
      negatives: negative kinds per clip, one file each (``NEGATIVES``).
      jitters_s: per-variant timing jitter std (s), cycled over the variants.
      seed: base seed; each file's seed is derived from it, the clip and the variant.
    """

    sample_rate: int = 22050
    variants: int = 2
    negatives: tuple[str, ...] = NEGATIVES
    jitters_s: tuple[float, ...] = (0.0, 0.01, 0.02)
    seed: int = 0


def _env(n: int, sr: int, decay_s: float) -> np.ndarray:
    return np.exp(-np.arange(n) / (sr * decay_s))


def _highpass(x: np.ndarray) -> np.ndarray:
    return np.diff(x, prepend=0.0)


def kick(sr: int, rng: np.random.Generator) -> np.ndarray:
    """A kick drum: a sine sweeping down from ~150 Hz to ~45 Hz, 0.25 s."""
    n = int(0.25 * sr)
    t = np.arange(n) / sr
    f0, f1 = 150.0 * rng.uniform(0.85, 1.15), 45.0 * rng.uniform(0.9, 1.1)
    freq = f1 + (f0 - f1) * np.exp(-t / 0.03)
    return np.sin(2 * np.pi * np.cumsum(freq) / sr) * _env(n, sr, 0.08)


def snare(sr: int, rng: np.random.Generator) -> np.ndarray:
    """A snare: white noise plus a 185 Hz tone, 0.2 s."""
    n = int(0.2 * sr)
    t = np.arange(n) / sr
    noise = _highpass(rng.standard_normal(n)) * _env(n, sr, 0.05)
    tone = np.sin(2 * np.pi * 185.0 * rng.uniform(0.9, 1.1) * t) * _env(n, sr, 0.03)
    return 0.5 * noise + 0.6 * tone


def hat(sr: int, rng: np.random.Generator) -> np.ndarray:
    """A closed hi-hat: twice high-passed noise, 0.06 s."""
    n = int(0.06 * sr)
    return _highpass(_highpass(rng.standard_normal(n))) * _env(n, sr, 0.012) * 0.25


def tone(timbre: str, freq: float, dur_s: float, sr: int) -> np.ndarray:
    """One note of ``timbre`` (``TIMBRES``) at ``freq`` Hz lasting ``dur_s`` s, peak ~1."""
    n = max(int(dur_s * sr), 1)
    t = np.arange(n) / sr
    if timbre == "sine":
        x = np.sin(2 * np.pi * freq * t)
    elif timbre in ("square", "saw"):
        ks = np.arange(1, int(sr / 2 / freq) + 1)
        ks = ks[ks % 2 == 1] if timbre == "square" else ks
        ks = ks[:20]
        x = np.sum(np.sin(2 * np.pi * freq * ks[:, None] * t) / ks[:, None], axis=0)
    elif timbre == "fm":
        index = 3.0 * np.exp(-t / 0.3)
        x = np.sin(2 * np.pi * freq * t + index * np.sin(2 * np.pi * 1.4 * freq * t))
    elif timbre == "pluck":  # Karplus-Strong: a noise burst through a damped delay line
        period = max(int(sr / freq), 2)
        buf = np.random.default_rng(int(freq * 1000)).uniform(-1, 1, period)
        chunks = []
        for _ in range(-(-n // period)):  # one period at a time (vectorised within it)
            chunks.append(buf)
            buf = 0.996 * 0.5 * (buf + np.roll(buf, -1))
        x = np.concatenate(chunks)[:n]
    else:
        raise ValueError(f"unknown timbre {timbre!r}; one of {', '.join(TIMBRES)}")
    attack = np.minimum(1.0, t / 0.005)
    release = np.minimum(1.0, (t[-1] - t) / 0.02 + 1e-3)
    return x / max(np.max(np.abs(x)), 1e-8) * attack * release


def _add(out: np.ndarray, x: np.ndarray, at: int, gain: float) -> None:
    if 0 <= at < len(out):
        end = min(len(out), at + len(x))
        out[at:end] += gain * x[: end - at]


def render_music(beats: np.ndarray, duration_s: float, seed: int, sample_rate: int = 22050
                 ) -> tuple[np.ndarray, dict]:
    """(n,) float32 music with percussion on ``beats`` (s), and what was drawn (for the manifest).

    Beat i gets a kick (even i) or a snare (odd i); a hat sits half-way to the next beat; the
    harmonic line plays one note per beat, held until the next one.
    """
    rng = np.random.default_rng(seed)
    sr = sample_rate
    out = np.zeros(round(duration_s * sr))
    timbre = str(rng.choice(TIMBRES))
    scale_name = str(rng.choice(sorted(SCALES)))
    root = int(rng.integers(57, 70))  # MIDI A3..A#4
    gains = {"kick": rng.uniform(0.7, 1.0), "snare": rng.uniform(0.4, 0.7),
             "hat": rng.uniform(0.15, 0.35), "line": rng.uniform(0.15, 0.3),
             "bass": rng.uniform(0.1, 0.25)}
    beats = np.sort(np.asarray(beats, np.float64))
    ends = np.append(beats[1:], duration_s)
    degree = 0
    scale = SCALES[scale_name]
    for i, (b, e) in enumerate(zip(beats, ends, strict=True)):
        at = round(b * sr)
        _add(out, kick(sr, rng) if i % 2 == 0 else snare(sr, rng), at,
             gains["kick"] if i % 2 == 0 else gains["snare"])
        _add(out, hat(sr, rng), round(0.5 * (b + e) * sr), gains["hat"])
        degree = int(np.clip(degree + rng.integers(-2, 3), -5, 9))
        octave, step = divmod(degree, len(scale))
        midi = root + 12 * octave + scale[step]
        freq = 440.0 * 2 ** ((midi - 69) / 12)
        dur = max(min(e - b, 2.0), 0.05)
        _add(out, tone(timbre, freq, dur, sr), at, gains["line"])
        if i % 2 == 0:
            _add(out, tone("sine", freq / 4, min(dur * 2, 2.0), sr), at, gains["bass"])
    out = out / max(np.max(np.abs(out)), 1e-8) * 0.9
    drawn = {"timbre": timbre, "scale": scale_name, "root_midi": root,
             "gains": {k: round(float(v), 4) for k, v in gains.items()}}
    return out.astype(np.float32), drawn


def negative_beats(kind: str, beats: np.ndarray, duration_s: float,
                   rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """Beat times (s) that do not follow ``beats`` (module docstring), and their parameters."""
    beats = np.sort(np.asarray(beats, np.float64))
    ibi = np.diff(beats)
    period = float(np.median(ibi)) if len(ibi) else 0.5
    if kind == "shifted":
        out, info = beats + period / 4, {"shift_s": period / 4}
    elif kind == "shuffled":
        out = beats[0] + np.concatenate([[0.0], np.cumsum(rng.permutation(ibi))])
        info = {}
    elif kind == "tempo":
        clip_bpm = 60.0 / period
        choices = np.arange(60.0, 181.0)
        choices = choices[np.abs(choices - clip_bpm) >= 0.25 * clip_bpm]
        bpm = float(rng.choice(choices))
        out = np.arange(rng.uniform(0, 60.0 / bpm), duration_s, 60.0 / bpm)
        info = {"bpm": bpm, "clip_bpm": round(clip_bpm, 3)}
    else:
        raise ValueError(f"unknown negative kind {kind!r}; one of {', '.join(NEGATIVES)}")
    return out[(out >= 0) & (out < duration_s)], info


def _seed(base: int, clip: str, variant: str) -> int:
    import hashlib

    digest = hashlib.sha256(f"{base}/{clip}/{variant}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def clip_items(name: str, beats: np.ndarray, duration_s: float, cfg: SynthConfig
               ) -> list[dict]:
    """Manifest items (without files) of one clip: ``cfg.variants`` positives, then negatives."""
    items = []
    for v in range(cfg.variants):
        seed = _seed(cfg.seed, name, f"positive{v}")
        jitter = cfg.jitters_s[v % len(cfg.jitters_s)]
        rng = np.random.default_rng(seed)
        music = np.sort(beats + jitter * rng.standard_normal(len(beats)))
        items.append({"kind": "positive", "variant": v, "seed": seed, "jitter_s": jitter,
                      "music_beats": music[(music >= 0) & (music < duration_s)]})
    for kind in cfg.negatives:
        seed = _seed(cfg.seed, name, kind)
        music, info = negative_beats(kind, beats, duration_s, np.random.default_rng(seed))
        items.append({"kind": kind, "variant": 0, "seed": seed, "music_beats": music, **info})
    return items


def synthesize_pairs(clips: Sequence[tuple[str, str, np.ndarray]], fps: float, out: Path,
                     cfg: SynthConfig = SynthConfig(), motion_fps: float | None = None,
                     robot: str = "g1") -> dict:
    """Write the music of every clip into ``out`` and its ``manifest.json``; returns the manifest.

    Args:
      clips: (name, motion file, body positions (T, K, 3) at ``fps``) per clip.
      fps: frame rate of the positions (the control rate).
      out: folder for ``<clip>_<kind><variant>.wav`` files and the manifest.
      cfg: synthesis settings.
      motion_fps: frame rate of motion files that carry none (recorded for the loaders).
      robot: the robot whose library gave the positions (recorded).
    """
    import soundfile as sf

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    items = []
    for name, motion, positions in clips:
        duration = positions.shape[0] / fps
        beats = motion_beats(positions, fps)
        if len(beats) < 2:
            raise ValueError(f"{motion}: {len(beats)} kinematic beats; need at least 2")
        for item in clip_items(name, beats, duration, cfg):
            item["music_beats"] = np.round(item["music_beats"], 4)  # as the manifest keeps them
            audio, drawn = render_music(item["music_beats"], duration, item["seed"],
                                        cfg.sample_rate)
            fname = f"{name}_{item['kind']}{item['variant']}.wav"
            sf.write(str(out / fname), audio, cfg.sample_rate, subtype="PCM_16")
            items.append({"clip": name, "motion": str(motion), "audio": fname,
                          "duration_s": round(duration, 4), **drawn, **item,
                          "music_beats": [round(float(b), 4) for b in item["music_beats"]],
                          "motion_beats": [round(float(b), 4) for b in beats]})
    manifest = {"version": MANIFEST_VERSION, "sample_rate": cfg.sample_rate, "fps": fps,
                "motion_fps": motion_fps, "robot": robot, "config": dataclasses.asdict(cfg),
                "motion_beats": {"definition": "strict local minima of the mean tracked-body "
                                 "speed, Gaussian-smoothed (ghost_jax.eval.beats)",
                                 "smooth_s": SMOOTH_S},
                "items": items}
    text = json.dumps(manifest, indent=1)
    (out / MANIFEST).write_text(text)
    return json.loads(text)


def synthesize_motions(motions: Sequence[str], motion_fps: float | None, out: Path,
                       cfg: SynthConfig = SynthConfig(), robot: str = "g1") -> dict:
    """``synthesize_pairs`` of motion files: their library at the control rate gives the
    tracked body positions (forward kinematics) whose speed minima are the beats."""
    from ghost_jax.conditioning.latent_run import library_of

    lib = library_of(robot, tuple(motions), motion_fps)
    body = np.asarray(lib.frames.body_pos)  # (N, K, 3)
    starts, lengths = np.asarray(lib.clip_start), np.asarray(lib.clip_length)
    clips = [(name, str(m), body[s : s + n]) for name, m, s, n
             in zip(lib.clip_names, motions, starts, lengths, strict=True)]
    return synthesize_pairs(clips, lib.fps, out, cfg, motion_fps, robot)

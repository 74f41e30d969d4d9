"""Text -> motion-latent generator: learning a two-caption toy set, CFG, EMA, crops, chains,
jerk, and the run directory and CLI (train, refuse, resume, generate, prompt errors)."""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import zlib

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tyro

from ghost_jax.cli.text2motion import Generate, TrainText2Motion, run_generate
from ghost_jax.cli.text2motion import run_train_text2motion as run_train
from ghost_jax.conditioning.motion_ae import FeatureStats, MotionAETrainConfig
from ghost_jax.conditioning.text.tokenize import TextInputError
from ghost_jax.conditioning.text2motion import (
    MotionDenoiser,
    SegmentTable,
    T2MTrainConfig,
    Text2MotionConfig,
    build_table,
    ema_update,
    make_train,
    plan_windows,
    sample_window,
    sample_windows,
    switch_jerk,
)
from ghost_jax.conditioning.text2motion.train import Data
from ghost_jax.motion.captions import load_captions
from ghost_jax.student.sampler import ddim_sample


class BagOfWords:
    """Deterministic toy sentence embedder: hashed bag of words, unit norm."""

    dim = 16
    name = "bag_of_words_test"

    def embed(self, texts: list[str]) -> np.ndarray:
        out = np.zeros((len(texts), self.dim), np.float32)
        for i, text in enumerate(texts):
            for word in text.lower().split():
                out[i, zlib.crc32(word.encode()) % self.dim] += 1.0
        return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-6)


# ------------------------------------------------------------------------ toy model (no data)
L, T = 4, 16
CFG = Text2MotionConfig(latent_dim=L, text_dim=8, window=T, patch=4, width=32, depth=1,
                        heads=2, diffusion_steps=20, sample_steps=4, max_prefix=8, overlap=4)


def _patterns() -> tuple[np.ndarray, np.ndarray]:
    """Two 200-frame latent clips: around +1 and around −1, each with its own wiggle."""
    t = np.arange(200)[:, None] / 50.0
    k = np.arange(1, L + 1)[None, :]
    return 1.0 + 0.3 * np.sin(2 * np.pi * t * k), -1.0 + 0.3 * np.cos(2 * np.pi * t * k)


def _toy_table() -> SegmentTable:
    return SegmentTable(seg_lo=jnp.array([0, 200]), seg_hi=jnp.array([200, 400]),
                        clip_lo=jnp.array([0, 200]), clip_hi=jnp.array([200, 400]),
                        row_segment=jnp.array([0, 1]), row_text=jnp.eye(8)[:2])


@pytest.fixture(scope="module")
def toy():
    """A generator trained for 200 steps on caption 0 -> pattern A, caption 1 -> pattern B."""
    a, b = _patterns()
    data = Data(_toy_table(), jnp.asarray(np.concatenate([a, b]), jnp.float32))
    train = T2MTrainConfig(batch_size=32, learning_rate=3e-3, warmup_steps=10,
                           steps_per_update=50, ema_decay=0.9)
    trainer = make_train(CFG, train)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0),
                                  FeatureStats(mean=jnp.zeros(L), std=jnp.ones(L)))
    update = jax.jit(trainer.update)
    losses = []
    for _ in range(4):
        state, metrics = update(state, data)
        losses.append(float(metrics["loss"].mean()))
    return trainer, state, losses


def _nearest(samples: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """(B,) RMS distance of each window (B, T, L) to the closest window of ``clip``."""
    wins = np.stack([clip[i : i + T] for i in range(len(clip) - T + 1)])
    return np.sqrt(((wins[None] - samples[:, None]) ** 2).mean((2, 3))).min(1)


def test_generator_learns_two_captions(toy):
    trainer, state, losses = toy
    assert losses[-1] < 0.5 * losses[0]
    text = jnp.repeat(jnp.eye(8)[:2], 6, axis=0)  # 6 samples of caption 0, 6 of caption 1
    z = np.asarray(jax.jit(lambda k: sample_window(
        CFG, state.ema, trainer.sched, k, text, jnp.zeros((12, T, L)), jnp.zeros((12, T)),
        2.0))(jax.random.PRNGKey(1)))
    a, b = _patterns()
    own = np.concatenate([_nearest(z[:6], a), _nearest(z[6:], b)])
    other = np.concatenate([_nearest(z[:6], b), _nearest(z[6:], a)])
    assert np.all(own < 0.4 * other), (own, other)


def test_guidance_zero_is_unconditional_and_one_conditional(toy):
    trainer, state, _ = toy
    model = MotionDenoiser(CFG)
    known = jnp.zeros((2, T, L)).at[:, :3].set(0.7)
    mask = jnp.zeros((2, T)).at[:, :3].set(1.0)
    text = jnp.eye(8)[:2]

    def only(drop: bool):  # the sampler on one branch of the model, prefix kept by hand
        def fn(x_t, t, _):
            m = mask[..., None]
            x0 = model.apply(state.ema, m * known + (1 - m) * x_t, t[:, 0], known, mask, text,
                             jnp.full((2,), drop))
            return m * known + (1 - m) * x0
        return jax.jit(lambda k: ddim_sample(fn, trainer.sched, k, None, known.shape, 4))

    guided = jax.jit(lambda k, g: sample_window(CFG, state.ema, trainer.sched, k, text, known,
                                                mask, g))
    key = jax.random.PRNGKey(3)
    chex.assert_trees_all_close(guided(key, 0.0), only(True)(key), atol=1e-5)
    chex.assert_trees_all_close(guided(key, 1.0), only(False)(key), atol=1e-5)
    np.testing.assert_array_equal(np.asarray(guided(key, 2.0))[:, :3], np.float32(0.7))


def test_ema_update_by_hand():
    ema, net = {"w": jnp.array([1.0, -2.0])}, {"w": jnp.array([3.0, 2.0])}
    # step 0: d = min(0.999, 1/10) = 0.1 -> 0.1·ema + 0.9·net
    chex.assert_trees_all_close(ema_update(ema, net, 0, 0.999), {"w": jnp.array([2.8, 1.6])})
    # step 990: d = min(0.999, 991/1000) = 0.991
    chex.assert_trees_all_close(ema_update(ema, net, 990, 0.999),
                                {"w": jnp.array([1.018, -1.964])}, atol=1e-6)
    # step 10^6: d = decay = 0.5
    chex.assert_trees_all_close(ema_update(ema, net, 10**6, 0.5), {"w": jnp.array([2.0, 0.0])})


def test_windows_crop_inside_their_segment():
    # clip 0: frames 0..29, segment [5, 25); clip 1: frames 30..37, segment [30, 38) (short)
    table = SegmentTable(seg_lo=jnp.array([5, 30]), seg_hi=jnp.array([25, 38]),
                         clip_lo=jnp.array([0, 30]), clip_hi=jnp.array([30, 38]),
                         row_segment=jnp.array([0, 1]), row_text=jnp.eye(2))
    latents = jnp.arange(38, dtype=jnp.float32)[:, None]  # latent = its frame index
    text, x0, mask = jax.jit(sample_windows, static_argnums=(3, 4, 5))(
        jax.random.PRNGKey(0), table, latents, 512, 10, 4, 0.5)
    x0, mask, row = np.asarray(x0[..., 0]), np.asarray(mask), np.asarray(text).argmax(1)
    k = mask.sum(1).astype(int)
    assert set(np.unique(k)) == {0, 1, 2, 3, 4} and np.all(mask[:, :1] >= mask[:, 1:2])
    first, after = x0[:, 0], x0[np.arange(len(k)), k]
    long, short = row == 0, row == 1
    assert np.all(first[long] >= 5 - k[long]) and np.all(first[long] >= 0)
    assert np.all(after[long] >= 5) and np.all(x0[long, -1] <= 24)  # new frames in [5, 25)
    assert np.all(np.diff(x0[long], axis=1) == 1)
    # the short clip starts at its first frame and repeats its last latent (37)
    np.testing.assert_array_equal(x0[short], np.minimum(30 + np.arange(10), 37)[None].repeat(
        short.sum(), 0))


def test_plan_windows_by_hand():
    assert plan_windows([10], window=6, overlap=2) == [(0, 0, 0), (0, 6, 2)]
    # prompt 0 covers 0..4; prompt 1 continues from its last 2 frames, then from its own
    assert plan_windows([5, 7], window=6, overlap=2) == [(0, 0, 0), (1, 5, 2), (1, 9, 2)]


def test_switch_jerk_finds_a_kink():
    q = np.zeros((40, 2))
    q[20:, 0] = 0.1 * np.arange(20)  # a velocity step at frame 20: jerk only next to it
    j = switch_jerk(q, fps=50.0, switch=20, radius=3)
    assert j["within_peak"] == pytest.approx(0.0, abs=1e-6)
    assert j["within_median"] == pytest.approx(0.0, abs=1e-6)
    assert j["switch_peak"] == pytest.approx(0.1 * 50.0**3)  # |Δ³q| = 0.1 at the kink


# --------------------------------------------------------- run directory and CLI (built-ins)
def _captions(path, spec):
    from ghost_jax.motion.builtin import builtin_clips

    frames = {c.name: c.num_frames for c in builtin_clips(spec)}
    words = {"raise_arms": ["raise both arms", "lift the arms up", "arms go up overhead"],
             "squat": ["squat down", "bend the knees low", "do a deep squat"]}
    clips = {f"builtin/{name}": {
        "source": "builtin", "licence": "Apache-2.0", "fps": 50.0, "frames": frames[name],
        "segments": [{"start_s": 0.0, "end_s": (frames[name] - 1) / 50.0, "train": w,
                      "eval": [w[0] + " slowly", "the robot does: " + w[1]]}]}
        for name, w in words.items()}
    clips["g1_moves/dance/not_in_library"] = {
        "source": "x", "licence": "CC-BY-4.0", "fps": 60.0, "frames": 61,
        "segments": [{"start_s": 0.0, "end_s": 1.0, "train": ["a", "b", "c"],
                      "eval": ["d", "e"]}]}
    path.write_text(json.dumps({"version": 1, "clips": clips}))
    return path


TRAIN_ARGS = ["--window", "16", "--patch", "4", "--width", "32", "--depth", "1", "--heads", "2",
              "--diffusion-steps", "20", "--sample-steps", "4", "--max-prefix", "8",
              "--overlap", "4", "--batch-size", "16", "--steps-per-update", "10",
              "--checkpoint-every", "1", "--learning-rate", "1e-3"]


@pytest.fixture(scope="module")
def t2m_run(tmp_path_factory):
    from ghost_jax.conditioning.latent_run import LatentRunConfig, train_latent
    from ghost_jax.robots import load_robot

    root = tmp_path_factory.mktemp("t2m")
    cfg = LatentRunConfig(latent_dim=8, window=4, hidden=(32,),
                          train=MotionAETrainConfig(steps=6, batch_size=32))
    train_latent(cfg, root / "latent", log=lambda *_: None)
    captions = _captions(root / "captions.json", load_robot("g1"))
    args = ["--latent-run", str(root / "latent"), "--captions", str(captions),
            "--out", str(root / "run"), "--steps", "20", *TRAIN_ARGS]
    assert run_train(tyro.cli(TrainText2Motion, args=args), embedder=BagOfWords()) == 0
    return root, args


def _rows(run):
    return list(csv.DictReader((run / "metrics.csv").open()))


def test_table_matches_builtin_clips_and_skips_others(t2m_run):
    from ghost_jax.conditioning.latent_run import library_of

    root, _ = t2m_run
    lib = library_of("g1", (), None)
    table, report = build_table(load_captions(root / "captions.json").segments, lib, BagOfWords())
    assert report["segments"] == 2 and report["rows"] == 6
    assert report["unmatched"] == ["g1_moves/dance/not_in_library"]
    clip = lib.clip_names.index("squat")
    np.testing.assert_array_equal(np.asarray(table.clip_lo)[1], np.asarray(lib.clip_start)[clip])
    np.testing.assert_allclose(np.linalg.norm(np.asarray(table.row_text), axis=1), 1.0,
                               rtol=1e-6)


def test_run_directory_refuses_and_resumes(t2m_run):
    root, args = t2m_run
    run = root / "run"
    config = json.loads((run / "config.json").read_text())
    assert config["kind"] == "text2motion" and config["model"]["latent_dim"] == 8
    assert config["text_encoder"] == {"name": "bag_of_words_test", "dim": 16}
    rows = _rows(run)
    assert [int(r["iteration"]) for r in rows] == [10, 20]
    assert all(np.isfinite(float(r["loss"])) and np.isfinite(float(r["held_out"]))
               for r in rows)
    with pytest.raises(ValueError, match="--resume"):
        run_train(tyro.cli(TrainText2Motion, args=args), embedder=BagOfWords())
    more = [a if a != "20" else "40" for a in args] + ["--resume"]
    assert run_train(tyro.cli(TrainText2Motion, args=more), embedder=BagOfWords()) == 0
    assert [int(r["iteration"]) for r in _rows(run)] == [10, 20, 30, 40]


def _has_gl() -> bool:
    from ghost_jax.eval.video import NoGLBackend, gl_context

    try:
        gl_context(8, 8)[0].free()
    except NoGLBackend:
        return False
    return True


def test_generate_writes_a_clip_with_a_switch(t2m_run, tmp_path, capsys):
    from ghost_jax.motion.formats import load_motion

    root, _ = t2m_run
    out, video = tmp_path / "gen.npz", tmp_path / "gen.gif"
    args = ["--run", str(root / "run"), "--text", "raise both arms", "--then", "squat down",
            "--at", "0.6", "--seconds", "1.0", "--out", str(out), "--json"]
    gl = _has_gl()
    if gl:
        args += ["--video", str(video), "--width", "64", "--height", "48", "--fast-render"]
    assert run_generate(tyro.cli(Generate, args=args), embedder=BagOfWords()) == 0
    summary = json.loads(capsys.readouterr().out)
    if gl:
        from PIL import Image

        assert summary["video"] == str(video) and Image.open(video).n_frames == 50
    clip = load_motion(out)
    assert clip.num_frames == 50 and clip.joint_pos.shape == (50, 29)
    assert np.all(np.isfinite(clip.root_pos)) and np.all(np.isfinite(clip.joint_pos))
    (switch,) = summary["switches"]
    assert switch["switch_frame"] == 30 and np.isfinite(switch["switch_peak"])


@pytest.mark.parametrize("flags, flag", [
    (["--text", ""], "--text"), (["--text", "   "], "--text"),
    (["--text", "wave", "--then", " ", "--at", "1.0"], "--then"),
])
def test_bad_prompts_are_refused_before_anything_loads(tmp_path, flags, flag):
    cmd = tyro.cli(Generate, args=["--run", str(tmp_path / "no_run"), "--out",
                                   str(tmp_path / "x.npz"), *flags])
    with pytest.raises(TextInputError, match=flag):
        run_generate(cmd, embedder=BagOfWords())
    assert not (tmp_path / "x.npz").exists()


def _student_file(latent_run, tmp_path, style_dim: int = 0, scale: float = 0.05):
    """An untrained (random) diffusion student file on the latent run's autoencoder (a content
    + style one with ``style_dim``-d style latents when it is > 0)."""
    from ghost_jax.conditioning.latent_run import load_latent_run
    from ghost_jax.envs import observations as O
    from ghost_jax.envs.config import TrackingConfig
    from ghost_jax.export import build_policy_file
    from ghost_jax.export.numpy_student import StudentArch
    from ghost_jax.export.student_file import build_student_file, save_student_file
    from ghost_jax.nets import NetworkConfig, make_actor_critic
    from ghost_jax.robots import load_robot
    from ghost_jax.student.dagger import StudentConfig
    from ghost_jax.student.denoiser import DiffusionStudent

    spec, rng = load_robot("g1"), np.random.default_rng(0)

    def rand(shapes, scale):
        return jax.tree.map(lambda x: jnp.asarray(scale * rng.normal(size=x.shape),
                                                  jnp.float32), shapes)

    env_cfg = TrackingConfig(history=2, future_steps=(1,))
    actor_spec = O.actor_spec(env_cfg, spec.num_joints)
    net_cfg = NetworkConfig(kind="mlp", actor_hidden=(16,), critic_hidden=(8,))
    network = make_actor_critic(net_cfg, actor_spec.size, 8, spec.num_joints)
    teacher = build_policy_file(net_cfg, rand(jax.eval_shape(network.init, jax.random.PRNGKey(0)),
                                              0.1), spec, env_cfg, actor_spec)
    student = StudentConfig(kind="diffusion", history=2, width=16, depth=1, diffusion_steps=10,
                            ddim_steps=2, style_source="latent" if style_dim else "none")
    a = spec.num_joints
    p = student.history * sum(O.proprio_sizes(a).values())
    ae, ae_params = load_latent_run(latent_run)
    style = (jnp.zeros((1, style_dim)),) if style_dim else ()
    variables = rand(jax.eval_shape(DiffusionStudent(a, width=16, depth=1).init,
                                    jax.random.PRNGKey(0), jnp.zeros((1, a)),
                                    jnp.zeros((1,), jnp.int32), jnp.zeros((1, ae.latent_dim)),
                                    jnp.zeros((1, p)), *style), scale)
    sf = build_student_file(teacher, StudentArch.from_config(student, a, style_dim=style_dim),
                            variables, ae, ae_params, 50.0, {"latent_run": str(latent_run)},
                            history=student.history)
    return save_student_file(sf, tmp_path / ("styled.npz" if style_dim else "student.npz"))


def test_run_text_drives_a_student_on_generated_latents(t2m_run, tmp_path, capsys):
    from ghost_jax.cli.text2motion import RunText, run_text
    from ghost_jax.motion.formats import load_motion

    root, _ = t2m_run
    args = ["--text", "squat down", "--student", str(_student_file(root / "latent", tmp_path)),
            "--generator", str(root / "run"), "--seconds", "0.4", "--out",
            str(tmp_path / "reference.npz")]
    assert run_text(tyro.cli(RunText, args=args), embedder=BagOfWords()) == 0
    out = capsys.readouterr().out
    assert load_motion(tmp_path / "reference.npz").num_frames == 20
    assert re.search(r"squat down: \d+ steps, E_mpkpe \d+\.\d+ m", out), out


@pytest.fixture()
def song_setup(t2m_run, tmp_path, capsys):
    """(play(*flags) -> printed lines, the song flags, run_text's base args, root) for a random
    content + style student, a 2 s click track and an untrained audio run."""
    librosa = pytest.importorskip("librosa")
    sf = pytest.importorskip("soundfile")
    from ghost_jax.cli.text2motion import RunText, run_text
    from ghost_jax.testing.audio_run import untrained_audio_run

    root, _ = t2m_run
    song = tmp_path / "song.wav"
    sr = 22050
    sf.write(str(song), librosa.clicks(times=np.arange(0.1, 1.9, 0.2), sr=sr,
                                       length=2 * sr).astype(np.float32), sr)
    audio_run = untrained_audio_run(tmp_path / "audio_run", latent_dim=8)
    styled = str(_student_file(root / "latent", tmp_path, style_dim=8, scale=0.5))
    base = ["--text", "squat down", "--student", styled, "--generator", str(root / "run"),
            "--seconds", "0.4"]

    def play(*flags):
        assert run_text(tyro.cli(RunText, args=[*base, *flags]), embedder=BagOfWords()) == 0
        return capsys.readouterr().out.splitlines()

    return play, ["--audio", str(song), "--audio-run", str(audio_run)], base, root


def test_run_text_with_a_song_styles_the_student(song_setup, tmp_path):
    """``run --audio SONG --audio-run RUN --alpha A``: a random content + style student plays
    the generated motion with the song's adapter latents as style and the dance is scored; a
    content-only student and a song shorter than the clip are refused."""
    from ghost_jax.cli.perform import StyleFlagError
    from ghost_jax.cli.text2motion import RunText, run_text
    from ghost_jax.conditioning.audio.features import AudioError

    play, song_flags, base, root = song_setup
    half = play(*song_flags, "--alpha", "0.5")
    assert re.search(r"squat down: \d+ steps, E_mpkpe \d+\.\d+ m", half[0]), half
    # the random student falls early: the dance is scored up to its termination
    assert re.match(r"dance: (BAS \d\.\d{3} \(\d+ music beats|fewer than 3 steps|no music beat "
                    r"in the \d\.\d\d s played)", half[1]), half
    plain = str(_student_file(root / "latent", tmp_path))
    cmd = tyro.cli(RunText, args=[*base[:3], plain, *base[4:], *song_flags])
    with pytest.raises(StyleFlagError, match="content-only student"):
        run_text(cmd, embedder=BagOfWords())
    cmd = tyro.cli(RunText, args=[*base[:-1], "3.0", *song_flags])
    with pytest.raises(AudioError, match="shorter than the clip"):
        run_text(cmd, embedder=BagOfWords())


@pytest.mark.slow  # three more plays (~15 s each on a busy 2-core CPU)
def test_run_text_alpha_zero_does_not_hear_the_song(song_setup):
    play, song_flags, _, _ = song_setup
    off, silent = play(*song_flags, "--alpha", "0"), play("--alpha", "0")
    assert off[0] == silent[0]  # α = 0: the song is not heard
    assert play(*song_flags, "--alpha", "0.5")[0] != off[0]  # α = 0.5: it is


# ------------------------------------------------- the clip split and the evaluator's adapter
def test_training_segments_leave_out_the_held_out_fold():
    from ghost_jax.conditioning.text2motion.run import Text2MotionRunConfig, training_segments
    from ghost_jax.motion.captions import CaptionSegment
    from ghost_jax.motion.splits import train_test_clips

    segs = [CaptionSegment(f"builtin/c{i}", float(j), j + 1.0, ("a", "b", "c"), ("d", "e"))
            for i in range(5) for j in range(2)]
    cfg = Text2MotionRunConfig(latent_run="x", captions="y", test_fold=1, num_folds=2)
    kept, held = training_segments(segs, cfg)
    _, expect = train_test_clips([s.clip for s in segs], 2, 1, 0)
    assert held == expect and 0 < len(held) < 5
    assert {s.clip for s in kept} == {s.clip for s in segs} - set(held)
    assert len(kept) == 2 * (5 - len(held))
    assert training_segments(segs, dataclasses.replace(cfg, test_fold=None)) == (segs, ())


def test_control_steps_cover_the_evaluator_window():
    from ghost_jax.conditioning.text2motion.evaluator_adapter import control_steps

    # 60 frames at 30 fps span 59/30 s; at 50 Hz that is 98.33 step intervals -> 99 + 1 steps
    # (one window of 100); equal rates: the same count.
    assert control_steps(60, 30.0, 50.0) == 100
    assert control_steps(10, 10.0, 10.0) == 10


def test_adapter_generates_fresh_clips_long_enough(t2m_run):
    from ghost_jax.conditioning.text2motion.evaluator_adapter import load_generator
    from ghost_jax.robots import load_robot

    root, _ = t2m_run
    generate = load_generator(root / "run", load_robot("g1"), 10.0, embedder=BagOfWords())
    a, b = generate(["squat down", "squat down"], 12)
    for clip in (a, b):
        assert (clip.num_frames - 1) / clip.fps >= 11 / 10.0 and clip.text == "squat down"
        assert np.all(np.isfinite(clip.joint_pos))
    assert not np.allclose(a.joint_pos, b.joint_pos)  # fresh keys: two samples


def test_adapter_refuses_another_robot(t2m_run):
    from types import SimpleNamespace

    from ghost_jax.conditioning.text2motion.evaluator_adapter import load_generator

    root, _ = t2m_run
    other = SimpleNamespace(name="h1")  # the adapter reads only the robot's name
    with pytest.raises(ValueError, match="robot 'g1'"):
        load_generator(root / "run", other, 10.0, embedder=BagOfWords())


def test_batched_single_windows_match_generate(t2m_run):
    from ghost_jax.conditioning.text2motion.run import (
        generate,
        generate_single_windows,
        load_text2motion_run,
    )

    root, _ = t2m_run
    run, key = load_text2motion_run(root / "run"), jax.random.PRNGKey(4)
    # chunk 1: the same noise as generate's first window, so the same clip
    (one,) = generate_single_windows(run, BagOfWords(), ["squat down"], 12, key, chunk=1)
    ref = generate(run, BagOfWords(), ["squat down"], [12], key).clip
    np.testing.assert_allclose(one.joint_pos, ref.joint_pos, atol=1e-5)
    three = generate_single_windows(run, BagOfWords(), ["squat down", "wave", "squat down"],
                                    12, key, chunk=2)  # one full chunk, one padded
    assert [c.num_frames for c in three] == [12] * 3 and three[1].text == "wave"
    assert not np.allclose(three[0].joint_pos, three[2].joint_pos)
    with pytest.raises(ValueError, match="one window"):
        generate_single_windows(run, BagOfWords(), ["wave"], 17, key)

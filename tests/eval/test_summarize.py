"""``mjx_eval.summarize`` on hand-made records: per-clip, per-category and overall means."""

from __future__ import annotations

import numpy as np
import pytest

from ghost_jax.eval.mjx_eval import summarize
from ghost_jax.motion.library import build_library, load_clips
from ghost_jax.robots import load_robot


def _records() -> dict:
    """3 clips over 4 steps: clip 0 plays to its end, clip 1 drifts past 0.5 m at step 2 (no
    termination flag), clip 2 terminates at step 1."""
    t, c = 4, 3
    mpkpe = np.array([[0.1, 0.2, 0.1], [0.1, 0.4, 0.3], [0.1, 0.6, 0.3], [0.1, 0.2, 0.3]])
    rec = {k: np.full((t, c), v, np.float32) for k, v in
           (("error/mpjpe", 0.2), ("error/mpkpe_local", 0.05), ("error/vel", 1.0))}
    rec["error/mpkpe"] = mpkpe.astype(np.float32)
    rec["termination"] = np.zeros((t, c), np.float32)
    rec["truncation"] = np.zeros((t, c), np.float32)
    rec["termination"][1, 2] = 1.0
    rec["truncation"][3, :2] = 1.0
    rec["done"] = rec["termination"] + rec["truncation"]
    return rec


def test_summarize_per_clip_and_category():
    out = summarize(_records(), ("a", "b", "c"), ("dance", "karate", "dance"))
    clips = out["clips"]
    assert [clips[n]["success"] for n in "abc"] == [1.0, 0.0, 0.0]
    assert [clips[n]["steps"] for n in "abc"] == [4, 4, 2]
    # Means over the steps each clip was alive: c stops after step 1 (0.1 + 0.3) / 2.
    np.testing.assert_allclose([clips[n]["e_mpkpe"] for n in "abc"], [0.1, 0.35, 0.2],
                               rtol=1e-6)
    np.testing.assert_allclose(out["overall"]["success"], 1 / 3)
    np.testing.assert_allclose(out["overall"]["e_mpkpe"], (0.1 + 0.35 + 0.2) / 3, rtol=1e-6)
    dance, karate = out["per_category"]["dance"], out["per_category"]["karate"]
    assert dance["clips"] == 2 and karate["clips"] == 1
    np.testing.assert_allclose(dance["success"], 0.5)
    np.testing.assert_allclose(dance["e_mpkpe"], 0.15, rtol=1e-6)
    np.testing.assert_allclose(karate["e_mpkpe"], 0.35, rtol=1e-6)


def test_summarize_without_categories_and_bad_count():
    out = summarize(_records(), ("a", "b", "c"))
    assert "per_category" not in out and "completion" not in out["overall"]
    with pytest.raises(ValueError, match="2 categories for 3 clips"):
        summarize(_records(), ("a", "b", "c"), ("x", "y"))
    with pytest.raises(ValueError, match="2 clip_steps for 3 clips"):
        summarize(_records(), ("a", "b", "c"), clip_steps=(4, 4))
    with pytest.raises(ValueError, match="clip names repeat"):  # rows would collapse
        summarize(_records(), ("a", "b", "a"))


def test_completion_is_the_played_fraction_of_each_clip():
    # a and b play all 4 steps of 4-step clips; c stops after 2 of its 5.
    out = summarize(_records(), ("a", "b", "c"), ("dance", "karate", "dance"), (4, 4, 5))
    assert [out["clips"][n]["completion"] for n in "abc"] == [1.0, 1.0, 0.4]
    np.testing.assert_allclose(out["overall"]["completion"], 2.4 / 3)
    np.testing.assert_allclose(out["per_category"]["dance"]["completion"], 0.7)


def test_clip_control_steps_match_the_env_clip_end():
    spec = load_robot("g1")
    lib = build_library(load_clips(spec, ("stand",)), spec)
    # 637 frames at 60 fps = 10.6 s = 530 control steps of 20 ms (the JazzWalk clip).
    lib = lib.replace(clip_length=np.array([637, 2, 61]), fps=60.0)
    assert lib.clip_control_steps(0.02) == (530, 1, 50)


def test_clip_categories_from_folders():
    spec = load_robot("g1")
    lib = build_library(load_clips(spec, ("stand",)), spec)
    assert lib.clip_categories == ("builtin",)
    lib = lib.replace(clip_sources=("builtin", "/d/g1_moves/dance/J.csv.gz",
                                    "rel/karate/M.csv.gz", "x.npz"))
    assert lib.clip_categories == ("builtin", "dance", "karate", ".")


def test_result_lines_per_clip_category_and_overall():
    from ghost_jax.eval.report import result_lines

    out = summarize(_records(), ("a", "b", "c"), ("dance", "karate", "dance"))
    lines = result_lines(out, where="eval.json")
    assert len(lines) == 3 + 2 + 1
    assert lines[2].startswith("c ") and "(2 steps)" in lines[2]
    assert lines[3].startswith("dance (2 clips)") and "success 0.500" in lines[3]
    assert lines[-1].startswith("overall: success 0.333") and lines[-1].endswith("(eval.json)")
    one = summarize(_records(), ("a", "b", "c"), ("dance",) * 3)
    assert len(result_lines(one)) == 4  # a single category adds no line

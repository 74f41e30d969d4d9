"""The shipped motion captions and their loader's validation."""

from __future__ import annotations

import copy
import itertools
import json
import math
import warnings

import pytest

from ghost_jax.motion.builtin import BUILTIN_CLIPS, BUILTIN_FPS
from ghost_jax.motion.captions import (
    DEFAULT_CAPTIONS,
    CaptionError,
    CaptionSegment,
    load_captions,
)

# The clip sets the file must cover (named by hand: a fresh clone has no ../shared data).
G1_MOVES = {
    "bonus": ("B_Fence1", "B_HandsUp"),
    "dance": ("B_DadDance", "B_LongDance", "B_StretchDance", "B_WiggleDance",
              "J_Dance0_StepTouch", "J_Dance11_Gnarly", "J_Dance17_Shuffle", "J_Dance18_TikTok",
              "J_Dance19_LetsGO", "J_Dance1_Modern", "J_Dance20_DWG", "J_Dance21_Blunt",
              "J_Dance22_Thrilling", "J_Dance23_MidnightSun", "J_Dance3_Woah",
              "J_Dance4_Broadway", "J_Dance5_Hype", "J_Dance6_Sassy", "J_Dance8_WestCoast",
              "J_Dance9_PeaceMaker", "J_ShortDance13_SingleLadies", "J_ShortDance15_Nineties",
              "J_ShortDance16_JazzWalk"),
    "karate": ("B_AttackKarate", "B_BowKarate", "B_CrazyChopsKarate", "B_ForwardKarate",
               "B_LongKarate", "M_Move1", "M_Move10", "M_Move11", "M_Move17", "M_Move19",
               "M_Move2", "M_Move20", "M_Move3", "M_Move4", "M_Move6", "M_Move7", "M_Move8",
               "M_Move9", "M_ShortMove12", "M_ShortMove14", "M_ShortMove15", "M_ShortMove16"),
}
GMT = ("airkick_stand", "basic_walk", "crouchwalk_stand", "dance", "dance_waltz", "kick_walk",
       "squat", "walk_stand")
EXPECTED = ({f"g1_moves/{cat}/{s}" for cat, stems in G1_MOVES.items() for s in stems}
            | {f"builtin/{n}" for n in BUILTIN_CLIPS} | {f"gmt/{s}" for s in GMT})


@pytest.fixture(scope="module")
def shipped():
    return load_captions()


def test_shipped_file_covers_every_clip_of_the_three_sets(shipped):
    assert len(EXPECTED) == 47 + 6 + 8
    assert set(shipped.keys) == EXPECTED
    assert len(shipped.keys) == len(set(shipped.keys))
    assert {c.licence for c in shipped.clips if c.key.startswith("g1_moves/")} == {"CC-BY-4.0"}
    assert {c.licence for c in shipped.clips if c.key.startswith("gmt/")} == {"Apache-2.0"}
    for name, (duration, _, _) in BUILTIN_CLIPS.items():
        clip = shipped.clip(f"builtin/{name}")
        assert clip.fps == BUILTIN_FPS
        assert clip.frames == round(duration * BUILTIN_FPS) + 1


def test_shipped_segments_cover_each_clip_with_enough_disjoint_captions(shipped):
    assert len(shipped.segments) >= len(EXPECTED)
    all_train = set()
    for clip in shipped.clips:
        segs = shipped.for_clip(clip.key)
        assert segs and segs[0].start_s == 0.0
        assert all(a.end_s == b.start_s for a, b in itertools.pairwise(segs))
        assert clip.duration - 1.0 / clip.fps <= segs[-1].end_s <= clip.duration
        for s in segs:
            assert isinstance(s, CaptionSegment) and s.clip == clip.key
            assert len(s.train) >= 3 and len(s.eval) >= 2
            assert len(set(s.train)) == len(s.train) and len(set(s.eval)) == len(s.eval)
            assert not set(s.train) & set(s.eval)
            for text in s.train + s.eval:
                assert text == text.strip() and text[0].isupper() and text.endswith(".")
                if "_" in clip.stem:  # no file names in captions (built-in names are words)
                    assert clip.stem.lower() not in text.lower()
            all_train.update(t.lower() for t in s.train)
    all_eval = {t.lower() for s in shipped.segments for t in s.eval}
    assert not all_train & all_eval  # the eval split never appears in training, anywhere


def test_library_names_map_to_keys(shipped):
    assert shipped.clip_key("J_ShortDance16_JazzWalk") == "g1_moves/dance/J_ShortDance16_JazzWalk"
    assert shipped.clip_key("M_Move1#2") == "g1_moves/karate/M_Move1"  # unique_names suffix
    assert shipped.clip_key("dance") == "gmt/dance"
    with pytest.raises(CaptionError, match=r"ambiguous.*builtin/squat.*gmt/squat"):
        shipped.clip_key("squat")
    assert shipped.clip_key("squat", source="builtin") == "builtin/squat"
    assert shipped.clip_key("squat", source="/data/gmt/squat.pkl") == "gmt/squat"
    with pytest.raises(CaptionError, match="no captions for clip 'moonwalk'"):
        shipped.for_clip("moonwalk")
    assert shipped.for_clip("wave_right") == shipped.for_clip("builtin/wave_right")


def test_shipped_frames_match_the_shared_clips(shipped, shared_data_dir):
    from ghost_jax.motion.formats import load_motion

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for path in sorted((shared_data_dir / "g1_moves").glob("*/*.csv.gz")):
            clip = load_motion(path, fps=60.0)
            record = shipped.clip(clip.name, source=str(path))
            assert record.key == f"g1_moves/{path.parent.name}/{clip.name}"
            assert (record.frames, record.fps) == (clip.num_frames, 60.0)
        for path in sorted((shared_data_dir / "gmt").glob("*.pkl")):
            clip = load_motion(path)
            record = shipped.clip(clip.name, source=str(path))
            assert record.frames == clip.num_frames
            assert math.isclose(record.fps, clip.fps, rel_tol=1e-3)


# ------------------------------------------------------------------------------ bad files

def _good() -> dict:
    seg = {"train": ["Raise the arm.", "Lift a hand up.", "Put one arm in the air."],
           "eval": ["Hand goes up.", "An arm rises."]}
    return {"version": 1, "clips": {"toy/set/wave": {
        "source": "test", "licence": "CC0", "fps": 10, "frames": 41,  # 4.0 s
        "segments": [{"start_s": 0.0, "end_s": 2.0, **seg},
                     {"start_s": 2.0, "end_s": 4.0, **copy.deepcopy(seg),
                      "eval": ["The hand is held high.", "One arm stays raised."]}]}}}


def _write(tmp_path, data) -> object:
    path = tmp_path / "captions.json"
    path.write_text(json.dumps(data))
    return path


def test_a_good_small_file_loads(tmp_path):
    caps = load_captions(_write(tmp_path, _good()))
    assert caps.keys == ("toy/set/wave",)
    assert [(s.start_s, s.end_s) for s in caps.for_clip("wave")] == [(0.0, 2.0), (2.0, 4.0)]
    assert caps.segments[1].train == ("Raise the arm.", "Lift a hand up.",
                                      "Put one arm in the air.")
    assert caps.segments[0].duration == 2.0 and caps.clip("wave").duration == 4.0


def _segment(data, i=0) -> dict:
    return data["clips"]["toy/set/wave"]["segments"][i]


def _unknown_version(d):
    d["version"] = 2


def _overlap(d):
    _segment(d, 1)["start_s"] = 1.5


def _gap(d):
    _segment(d, 1)["start_s"] = 2.5


def _out_of_order(d):
    segs = d["clips"]["toy/set/wave"]["segments"]
    segs.reverse()


def _past_end(d):
    _segment(d, 1)["end_s"] = 4.5


def _short_of_end(d):
    _segment(d, 1)["end_s"] = 3.5


def _few_train(d):
    _segment(d)["train"].pop()


def _few_eval(d):
    _segment(d, 1)["eval"].pop()


def _in_both(d):
    _segment(d)["eval"][0] = "raise the arm"


def _empty_caption(d):
    _segment(d)["train"][1] = "  "


def _eval_trained_elsewhere(d):
    _segment(d, 1)["train"][0] = "An arm rises."


def _bad_fps(d):
    d["clips"]["toy/set/wave"]["fps"] = 0


@pytest.mark.parametrize("mutate, message", [
    (_unknown_version, "unknown captions version 2"),
    (_overlap, "segment 1: 'start_s' 1.5 overlaps the previous one"),
    (_gap, "segment 1: 'start_s' 2.5 leaves a gap"),
    (_out_of_order, "segment 0: 'start_s' 2 leaves a gap"),
    (_past_end, "segment 1: 'end_s' 4.5 is past the clip's end"),
    (_short_of_end, "segments end at 3.5 s, before the clip's end"),
    (_few_train, "segment 0: 'train' has 2 caption.*at least 3"),
    (_few_eval, "segment 1: 'eval' has 1 caption.*at least 2"),
    (_in_both, "segment 0: caption in both 'train' and 'eval': 'raise the arm'"),
    (_empty_caption, "segment 0: 'train' holds an empty"),
    (_eval_trained_elsewhere, "eval caption 'An arm rises.' is also a train caption"),
    (_bad_fps, "'fps' must be a positive number"),
])
def test_bad_files_name_the_clip_and_field(tmp_path, mutate, message):
    data = _good()
    mutate(data)
    with pytest.raises(CaptionError, match=message) as err:
        load_captions(_write(tmp_path, data))
    assert isinstance(err.value, ValueError)
    if "version" not in message:
        assert "clip 'toy/set/wave'" in str(err.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(CaptionError, match="no such caption file"):
        load_captions(tmp_path / "absent.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CaptionError, match="not valid JSON"):
        load_captions(bad)


def test_default_path_is_inside_the_package():
    assert DEFAULT_CAPTIONS.is_file()
    assert DEFAULT_CAPTIONS.parent.name == "captions"
    assert DEFAULT_CAPTIONS.parent.parent.parent.name == "ghost_jax"

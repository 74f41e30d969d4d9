"""Paired-dataset loaders on tiny AIST++ and FineDance layouts written by the tests."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

sf = pytest.importorskip("soundfile")

from ghost_jax.conditioning.audio.datasets import (  # noqa: E402
    AISTPP_FPS,
    FINEDANCE_FPS,
    DatasetError,
    aistpp_music_id,
    aistpp_pairs,
    finedance_pairs,
    load_aistpp_keypoints,
    load_aistpp_motion,
    load_finedance_motion,
)

SEQ = "gBR_sBM_cAll_d04_mBR0_ch01"


def _wav(path, seconds=1.5):
    path.parent.mkdir(parents=True, exist_ok=True)
    sf.write(str(path), 0.1 * np.sin(np.arange(int(seconds * 22050)) * 0.05), 22050)


@pytest.fixture()
def aist(tmp_path):
    (tmp_path / "motions").mkdir()
    (tmp_path / "keypoints3d").mkdir()
    n = 30
    motion = {"smpl_poses": np.zeros((n, 72)), "smpl_trans": np.ones((n, 3)),
              "smpl_scaling": np.array([93.0]), "smpl_loss": 1.0}
    (tmp_path / "motions" / f"{SEQ}.pkl").write_bytes(pickle.dumps(motion))
    (tmp_path / "motions" / "gJB_sFM_cAll_d07_mJB5_ch11.pkl").write_bytes(pickle.dumps(motion))
    kp = {"keypoints3d": np.zeros((n, 17, 3)), "keypoints3d_optim": np.ones((n, 17, 3))}
    (tmp_path / "keypoints3d" / f"{SEQ}.pkl").write_bytes(pickle.dumps(kp))
    _wav(tmp_path / "wav" / "mBR0.wav")
    _wav(tmp_path / "wav" / "mJB5.wav")
    return tmp_path


def test_aistpp_music_id():
    assert aistpp_music_id(SEQ) == "mBR0"
    assert aistpp_music_id("gLH_sBM_cAll_d16_mLH2_ch03") == "mLH2"
    with pytest.raises(DatasetError, match=r"no AIST\+\+ music id"):
        aistpp_music_id("dance_01")


def test_aistpp_layout(aist):
    pairs = aistpp_pairs(aist)
    assert [(p.name, p.music_id) for p in pairs] == [
        (SEQ, "mBR0"), ("gJB_sFM_cAll_d07_mJB5_ch11", "mJB5")]
    assert pairs[0].music == aist / "wav" / "mBR0.wav" and pairs[0].fps == AISTPP_FPS
    m = load_aistpp_motion(pairs[0].motion)
    assert m["smpl_poses"].shape == (30, 72) and m["smpl_trans"].shape == (30, 3)
    assert m["smpl_scaling"].tolist() == [93.0]
    np.testing.assert_array_equal(load_aistpp_keypoints(aist, SEQ), np.ones((30, 17, 3)))


def test_aistpp_errors(aist):
    (aist / "wav" / "mJB5.wav").unlink()
    with pytest.raises(DatasetError, match=r"mJB5.wav is missing"):
        aistpp_pairs(aist)
    with pytest.raises(DatasetError, match=r"music: no such folder"):
        aistpp_pairs(aist, music_dir="music")
    bad = aist / "motions" / "bad.pkl"
    bad.write_bytes(pickle.dumps({"smpl_poses": np.zeros((4, 70)), "smpl_trans": np.zeros((4, 3))}))
    with pytest.raises(DatasetError, match=r"bad.pkl: smpl_poses \(4, 70\)"):
        load_aistpp_motion(bad)
    evil = aist / "motions" / "evil.pkl"
    evil.write_bytes(pickle.dumps({"f": print}))
    with pytest.raises(DatasetError):
        load_aistpp_motion(evil)
    with pytest.raises(DatasetError, match=r"no such keypoints file"):
        load_aistpp_keypoints(aist, "gJB_sFM_cAll_d07_mJB5_ch11")


def test_finedance_layout(tmp_path):
    (tmp_path / "motion").mkdir()
    data = np.arange(20 * 315, dtype=np.float32).reshape(20, 315)
    np.save(tmp_path / "motion" / "001.npy", data)
    np.save(tmp_path / "motion" / "002.npy", data)
    _wav(tmp_path / "music_wav" / "001.wav")
    _wav(tmp_path / "music_wav" / "002.wav")
    pairs = finedance_pairs(tmp_path)
    assert [(p.name, p.music.name, p.fps) for p in pairs] == [
        ("001", "001.wav", FINEDANCE_FPS), ("002", "002.wav", FINEDANCE_FPS)]
    m = load_finedance_motion(pairs[0].motion)
    np.testing.assert_array_equal(m["trans"], data[:, :3])
    assert m["poses"].shape == (20, 312)
    (tmp_path / "music_wav" / "002.wav").unlink()
    with pytest.raises(DatasetError, match=r"002.wav is missing"):
        finedance_pairs(tmp_path)
    np.save(tmp_path / "motion" / "003.npy", np.zeros(5))
    with pytest.raises(DatasetError, match=r"003.npy: motion is \(5,\)"):
        load_finedance_motion(tmp_path / "motion" / "003.npy")
    with pytest.raises(DatasetError, match=r"no such folder"):
        finedance_pairs(tmp_path / "nowhere")

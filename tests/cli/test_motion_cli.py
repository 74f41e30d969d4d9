"""``ghost-jax motion ...`` end to end through ``main(argv)``: outputs and exit codes."""

from __future__ import annotations

import json
import os
import pickle

import numpy as np
import pytest

from ghost_jax.cli.main import main
from ghost_jax.motion.builtin import BUILTIN_CLIPS


@pytest.fixture(scope="module")
def builtin_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("builtin")
    assert main(["motion", "builtin", "--out", str(out)]) == 0
    return out


def test_builtin_then_inspect_json(builtin_dir, capsys):
    capsys.readouterr()
    paths = sorted(str(p) for p in builtin_dir.glob("*.npz"))
    assert len(paths) == len(BUILTIN_CLIPS)
    assert main(["motion", "inspect", *paths, "--json"]) == 0
    records = json.loads(capsys.readouterr().out)
    assert {r["name"] for r in records} == set(BUILTIN_CLIPS)
    for r in records:
        assert r["fps"] == 50.0 and r["frames"] > 100 and r["text"]
        assert r["joint_limit_violations"] == []
        assert 0.5 < r["root_height_min"] <= r["root_height_max"] < 0.9


def test_convert_resamples(builtin_dir, tmp_path, capsys):
    dst = tmp_path / "wave30.npz"
    assert main(["motion", "convert", str(builtin_dir / "wave_right.npz"), str(dst),
                 "--fps", "30"]) == 0
    capsys.readouterr()
    assert main(["motion", "inspect", str(dst), "--json"]) == 0
    (record,) = json.loads(capsys.readouterr().out)
    assert record["fps"] == 30.0
    assert record["duration_s"] == pytest.approx(5.5, abs=1 / 30)


def _csv(path, rows):
    path.write_text("\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")


def _frames(n=5):
    row = np.zeros(36)
    row[2], row[6] = 0.79, 1.0  # root height, quaternion w (x, y, z, w order)
    return np.tile(row, (n, 1))


@pytest.mark.parametrize(
    "case, expect",
    [("nan", "nan"), ("cols35", "35 columns"), ("evil", "refusing to unpickle"),
     ("missing", "")],
)
def test_bad_inputs_fail_with_one_line(case, expect, tmp_path, capsys):
    marker = tmp_path / "pwned"
    if case == "nan":
        rows = _frames()
        rows[2, 10] = np.nan
        path = tmp_path / "nan.csv"
        _csv(path, rows)
    elif case == "cols35":
        path = tmp_path / "short.csv"
        _csv(path, _frames()[:, :35])
    elif case == "evil":

        class Evil:
            def __reduce__(self):
                return (os.system, (f"touch {marker}",))

        path = tmp_path / "evil.pkl"
        path.write_bytes(pickle.dumps({"fps": 30, "root_pos": Evil()}))
    else:
        path = tmp_path / "does_not_exist.csv"
    code = main(["motion", "inspect", str(path), "--fps", "60"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: ") and expect in err[0]
    assert not marker.exists()

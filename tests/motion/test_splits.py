"""The shipped g1_moves split: 40 training clips, 7 held out, never both."""

import json

import pytest

from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.motion.splits import available_splits, load_split, split_paths


def test_g1_moves_split_shape():
    split = load_split("g1_moves")
    assert len(split.train) == 40 and len(split.heldout) == 7
    assert not set(split.train) & set(split.heldout)
    categories = [key.split("/")[0] for key in split.heldout]
    assert categories.count("dance") >= 3 and categories.count("karate") >= 3
    assert "g1_moves" in available_splits()


def test_split_resolves_every_clip(shared_data_dir):
    split = load_split("g1_moves")
    root = shared_data_dir / "g1_moves"
    train, heldout = split_paths(split, root, "train"), split_paths(split, root, "heldout")
    on_disk = {f"{p.parent.name}/{p.name[:-7]}" for p in root.glob("*/*.csv.gz")}
    assert {f"{p.parent.name}/{p.name[:-7]}" for p in train + heldout} == on_disk


def test_missing_clip_and_bad_files(tmp_path):
    split = load_split("g1_moves")
    with pytest.raises(FileNotFoundError, match="not found"):
        split_paths(split, tmp_path, "heldout")
    with pytest.raises(ValueError, match="part"):
        split.part("test")
    bad = tmp_path / "bad.json"
    for doc, match in [
        ({"version": 2}, "version 1"),
        ({"version": 1, "train": ["a/b"], "heldout": []}, "non-empty"),
        ({"version": 1, "train": ["a/b", "a/b"], "heldout": ["a/c"]}, "twice"),
        ({"version": 1, "train": ["a/b"], "heldout": ["a/b"]}, "both parts"),
    ]:
        bad.write_text(json.dumps(doc))
        with pytest.raises(MotionFormatError, match=match):
            load_split(path=bad)
    with pytest.raises(FileNotFoundError, match="shipped"):
        load_split("nope")


def test_cli_prints_a_part(tmp_path, capsys):
    from ghost_jax.cli.main import main

    split = load_split("g1_moves")
    for key in split.heldout:
        (tmp_path / key).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f"{key}.csv.gz").write_bytes(b"")
    assert main(["motion", "split", "g1_moves", "--root", str(tmp_path), "--part", "heldout"]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(tmp_path / f"{key}.csv.gz") for key in split.heldout]
    assert main(["motion", "split", "g1_moves", "--root", str(tmp_path)]) == 2  # train missing
    assert "not found" in capsys.readouterr().err

"""Fixed train / held-out splits of motion datasets, shipped with the package.

A split file (``ghost_jax/data/splits/<name>.json``) names clips by ``<category>/<stem>``
relative to the dataset's root folder (for g1_moves: ``dance/J_Dance1_Modern`` is
``<root>/dance/J_Dance1_Modern.csv.gz``). The clips themselves are not shipped; a split only
says which clips a teacher may train on and which it must never see, so that a generalisation
figure means the same thing in every run.

K-fold splits of captioned clips (``kfold_clips``, ``train_test_clips``) are by clip, never by
window: the text-motion evaluator and the text-to-motion generator (``--test-fold``) hold out
the same clips, so a generator evaluated on a fold has not seen its clips' captions.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from ghost_jax.motion.clip import MotionFormatError

_SPLITS_DIR = Path(__file__).resolve().parent.parent / "data" / "splits"
PARTS = ("train", "heldout")
SUFFIXES = (".csv.gz", ".csv", ".npz", ".pkl")


@dataclasses.dataclass(frozen=True)
class MotionSplit:
    """Clip keys (``<category>/<stem>``) of a dataset's training and held-out parts."""

    name: str
    dataset: str
    rule: str
    train: tuple[str, ...]
    heldout: tuple[str, ...]

    def part(self, part: str) -> tuple[str, ...]:
        """The keys of ``part`` (``train`` or ``heldout``)."""
        if part not in PARTS:
            raise ValueError(f"split part must be one of {PARTS}, not {part!r}")
        return self.train if part == "train" else self.heldout


def available_splits() -> tuple[str, ...]:
    """Names of the shipped splits."""
    return tuple(sorted(p.stem for p in _SPLITS_DIR.glob("*.json")))


def load_split(name: str = "g1_moves", path: str | Path | None = None) -> MotionSplit:
    """The shipped split ``name`` (or the split file at ``path``), checked: both parts
    non-empty, no key twice, no key in both parts."""
    file = Path(path) if path is not None else _SPLITS_DIR / f"{name}.json"
    if not file.is_file():
        raise FileNotFoundError(f"no split {name!r} (shipped: {', '.join(available_splits())})")
    try:
        doc = json.loads(file.read_text())
    except json.JSONDecodeError as err:
        raise MotionFormatError(f"{file}: not valid JSON ({err})") from None
    if not isinstance(doc, dict) or doc.get("version") != 1:
        raise MotionFormatError(f"{file}: expected a version 1 split object")
    parts = {}
    for part in PARTS:
        keys = doc.get(part)
        if not isinstance(keys, list) or not keys or not all(
            isinstance(k, str) and k.count("/") == 1 for k in keys
        ):
            raise MotionFormatError(f"{file}: '{part}' must be a non-empty list of "
                                    "'<category>/<stem>' strings")
        if len(set(keys)) != len(keys):
            raise MotionFormatError(f"{file}: '{part}' names a clip twice")
        parts[part] = tuple(keys)
    both = set(parts["train"]) & set(parts["heldout"])
    if both:
        raise MotionFormatError(f"{file}: clips in both parts: {sorted(both)}")
    return MotionSplit(name=file.stem, dataset=str(doc.get("dataset", file.stem)),
                       rule=str(doc.get("rule", "")), **parts)


def split_paths(split: MotionSplit, root: str | Path, part: str) -> list[Path]:
    """The motion files of ``part`` under the dataset folder ``root`` (``<root>/<category>/
    <stem>`` with any supported suffix); a missing clip is an error naming it."""
    root = Path(root)
    paths, missing = [], []
    for key in split.part(part):
        found = [root / f"{key}{s}" for s in SUFFIXES if (root / f"{key}{s}").is_file()]
        (paths.append(found[0]) if found else missing.append(key))
    if missing:
        raise FileNotFoundError(f"{root}: {len(missing)} clips of split {split.name!r} "
                                f"({part}) not found, e.g. {missing[0]}")
    return paths


def kfold_clips(clip_names: Sequence[str], num_folds: int, seed: int = 0
                ) -> tuple[tuple[str, ...], ...]:
    """Deterministic k-fold of the distinct clip names: sorted, shuffled by ``seed``, dealt
    round-robin (fold sizes differ by at most one)."""
    names = sorted(set(clip_names))
    if not 2 <= num_folds <= len(names):
        raise ValueError(f"num_folds must be in [2, {len(names)}] for {len(names)} clips, got "
                         f"{num_folds}")
    order = np.random.default_rng(seed).permutation(len(names))
    return tuple(tuple(sorted(names[i] for i in order[f::num_folds])) for f in range(num_folds))


def check_disjoint(*groups: Iterable[str]) -> None:
    """ValueError naming a clip that is in two of ``groups`` (folds, train vs test, ...)."""
    seen: dict[str, int] = {}
    for g, group in enumerate(groups):
        for name in group:
            if name in seen and seen[name] != g:
                raise ValueError(f"clip {name!r} is in groups {seen[name]} and {g}: splits must "
                                 "be by clip")
            seen[name] = g


def train_test_clips(clip_names: Sequence[str], num_folds: int, test_fold: int, seed: int = 0
                     ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(train clips, test clips): fold ``test_fold`` of ``kfold_clips`` is held out."""
    folds = kfold_clips(clip_names, num_folds, seed)
    if not 0 <= test_fold < num_folds:
        raise ValueError(f"test_fold must be in [0, {num_folds}), got {test_fold}")
    check_disjoint(*folds)
    train = tuple(sorted(n for f, fold in enumerate(folds) if f != test_fold for n in fold))
    return train, folds[test_fold]

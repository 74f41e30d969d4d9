"""BVH motion capture files: reader, writer and the joint maps of common skeletons.

``HIERARCHY`` holds ``ROOT``/``JOINT`` blocks with ``OFFSET x y z``, ``CHANNELS n ...`` (any of
``X/Y/Zposition`` and ``X/Y/Zrotation`` in any order) and ``End Site`` leaves; ``MOTION`` holds
``Frames: T``, ``Frame Time: dt`` and T lines of numbers, one per channel in hierarchy order.
Rotations are intrinsic in the listed channel order, in degrees; position channels replace the
joint's offset. Lengths are multiplied by ``scale`` (e.g. 0.01 for centimetres). End sites become
joints named ``<parent>_end`` with no channels.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ghost_jax.motion.clip import MotionFormatError
from ghost_jax.motion.skeleton import HumanMotion, Skeleton, euler_to_quat, quat_to_euler

AXES = "XYZ"
CHANNEL_RE = re.compile(r"^([XYZ])(position|rotation)$", re.IGNORECASE)


@dataclasses.dataclass
class _Joint:
    name: str
    parent: int
    offset: list[float]
    channels: list[str]
    line: int


class _Lines:
    """Token stream over a BVH file that knows the line each token came from."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.tokens = [(tok, i + 1) for i, line in enumerate(text.splitlines())
                       for tok in line.split()]
        self.pos = 0

    def error(self, message: str) -> MotionFormatError:
        line = self.tokens[min(self.pos, len(self.tokens) - 1)][1] if self.tokens else 1
        return MotionFormatError(f"{self.path}: line {line}: {message}")

    def next(self, what: str) -> str:
        if self.pos >= len(self.tokens):
            raise self.error(f"file ends where {what} was expected")
        tok = self.tokens[self.pos][0]
        self.pos += 1
        return tok

    def expect(self, word: str) -> None:
        tok = self.next(f"'{word}'")
        if tok.upper() != word.upper():
            self.pos -= 1
            raise self.error(f"expected '{word}', found '{tok}'")

    def number(self, what: str) -> float:
        tok = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            self.pos -= 1
            raise self.error(f"{what} must be a number, found '{tok}'") from None
        if not np.isfinite(value):
            self.pos -= 1
            raise self.error(f"{what} is {tok}")
        return value

    @property
    def line(self) -> int:
        return self.tokens[min(self.pos, len(self.tokens) - 1)][1]


def _parse_joint(lines: _Lines, name: str, parent: int, joints: list[_Joint]) -> None:
    me = len(joints)
    joints.append(_Joint(name, parent, [], [], lines.line))
    lines.expect("{")
    while True:
        tok = lines.next("OFFSET, CHANNELS, JOINT, End Site or '}'")
        key = tok.upper()
        if key == "OFFSET":
            joints[me].offset = [lines.number(f"OFFSET {a} of {name}") for a in AXES]
        elif key == "CHANNELS":
            count = lines.number(f"CHANNELS count of {name}")
            if count != int(count) or not 0 <= count <= 6:
                raise lines.error(f"{name}: CHANNELS count {count} (0 to 6)")
            for _ in range(int(count)):
                ch = lines.next(f"a channel of {name}")
                if not CHANNEL_RE.match(ch):
                    lines.pos -= 1
                    raise lines.error(f"{name}: unknown channel '{ch}' (or CHANNELS counts "
                                      "more channels than it lists)")
                joints[me].channels.append(ch[0].upper() + ch[1:].lower())
        elif key == "JOINT":
            _parse_joint(lines, lines.next("a joint name"), me, joints)
        elif key == "END":
            lines.expect("Site")
            joints.append(_Joint(f"{name}_end", me, [], [], lines.line))
            lines.expect("{")
            lines.expect("OFFSET")
            joints[-1].offset = [lines.number(f"End Site OFFSET {a} of {name}") for a in AXES]
            lines.expect("}")
        elif key == "}":
            break
        else:
            lines.pos -= 1
            raise lines.error(f"{name}: unexpected '{tok}'")
    rot = [c for c in joints[me].channels if c.endswith("rotation")]
    if len(rot) not in (0, 3):
        raise lines.error(f"{name}: {len(rot)} rotation channels (0 or 3)")
    if not joints[me].offset:
        raise lines.error(f"{name}: no OFFSET")


def load_bvh(path: str | Path, scale: float = 1.0, fps: float | None = None) -> HumanMotion:
    """A BVH file as a :class:`HumanMotion` (lengths times ``scale``; ``fps`` overrides the
    file's ``Frame Time``)."""
    path = Path(path)
    try:
        text = path.read_text(errors="strict")
    except (OSError, UnicodeDecodeError) as err:
        raise MotionFormatError(f"{path}: cannot read ({err})") from None
    lines = _Lines(path, text)
    lines.expect("HIERARCHY")
    lines.expect("ROOT")
    joints: list[_Joint] = []
    _parse_joint(lines, lines.next("the root's name"), -1, joints)
    lines.expect("MOTION")
    lines.expect("Frames:")
    count = lines.number("the frame count")
    if count != int(count) or count < 2:
        lines.pos -= 1
        raise lines.error(f"Frames: {count} (a clip needs at least 2 whole frames)")
    lines.expect("Frame")
    lines.expect("Time:")
    frame_time = lines.number("the frame time")
    if frame_time <= 0:
        lines.pos -= 1
        raise lines.error(f"Frame Time {frame_time} must be > 0")
    n_chan = sum(len(j.channels) for j in joints)
    values = _motion_table(path, text, lines, int(count), n_chan)
    return _motion(path, joints, values, scale, float(fps) if fps else 1.0 / frame_time)


def _motion_table(path: Path, text: str, lines: _Lines, count: int, n_chan: int) -> np.ndarray:
    """(T, C) channel values: the rest of the file, one frame per non-empty line."""
    first = lines.tokens[lines.pos][1] if lines.pos < len(lines.tokens) else None
    rows = []
    if first is not None:
        for i, line in enumerate(text.splitlines()[first - 1:], start=first):
            if not line.strip():
                continue
            parts = line.split()
            if len(parts) != n_chan:
                raise MotionFormatError(f"{path}: line {i}: {len(parts)} values, the hierarchy "
                                        f"has {n_chan} channels")
            try:
                rows.append([float(v) for v in parts])
            except ValueError:
                raise MotionFormatError(f"{path}: line {i}: a value is not a number") from None
            if not np.isfinite(rows[-1]).all():
                raise MotionFormatError(f"{path}: line {i}: NaN or inf in the motion data")
    if len(rows) != count:
        raise MotionFormatError(f"{path}: Frames: {count} but {len(rows)} frame lines")
    return np.array(rows, dtype=np.float64).reshape(count, n_chan)


def _motion(path: Path, joints: list[_Joint], values: np.ndarray, scale: float, fps: float
            ) -> HumanMotion:
    t, n = values.shape[0], len(joints)
    offsets = scale * np.array([j.offset for j in joints], np.float64)
    local_pos = np.broadcast_to(offsets, (t, n, 3)).copy()
    local_quat = np.zeros((t, n, 4))
    local_quat[..., 0] = 1.0
    col = 0
    for i, j in enumerate(joints):
        cols = {c: col + k for k, c in enumerate(j.channels)}
        for a, axis in enumerate(AXES):
            if f"{axis}position" in cols:
                local_pos[:, i, a] = scale * values[:, cols[f"{axis}position"]]
        order = "".join(c[0] for c in j.channels if c.endswith("rotation"))
        if order:
            angles = values[:, [cols[f"{a}rotation"] for a in order]]
            local_quat[:, i] = euler_to_quat(angles, order)
        col += len(j.channels)
    names = [j.name for j in joints]
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise MotionFormatError(f"{path}: joint names {dup} appear more than once")
    skeleton = Skeleton(tuple(names), np.array([j.parent for j in joints]), offsets)
    return HumanMotion(name=path.stem, source=str(path), skeleton=skeleton, fps=fps,
                       local_pos=local_pos, local_quat=local_quat)


def save_bvh(motion: HumanMotion, path: str | Path, order: str = "ZXY",
             scale: float = 1.0) -> Path:
    """Write ``motion`` as BVH: the root with 6 channels, every other joint with 3 rotations in
    ``order``; joints named ``*_end`` without children become End Sites. Lengths are divided by
    ``scale`` (the inverse of :func:`load_bvh`'s). Returns the path."""
    path = Path(path)
    sk = motion.skeleton
    children = {i: [c for c in range(sk.num_joints) if sk.parents[c] == i]
                for i in range(sk.num_joints)}
    leaf_end = {i for i in range(1, sk.num_joints)
                if sk.names[i].endswith("_end") and not children[i]}
    out = ["HIERARCHY"]
    written: list[int] = []

    def block(i: int, depth: int) -> None:
        pad = "  " * depth
        off = " ".join(f"{v / scale:.9g}" for v in sk.offsets[i])
        if i in leaf_end:
            out.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {off}", f"{pad}}}"])
            return
        written.append(i)
        out.append(f"{pad}{'ROOT' if i == 0 else 'JOINT'} {sk.names[i]}")
        out.extend([f"{pad}{{", f"{pad}  OFFSET {off}"])
        rot = " ".join(f"{a}rotation" for a in order.upper())
        pos = "Xposition Yposition Zposition " if i == 0 else ""
        out.append(f"{pad}  CHANNELS {6 if i == 0 else 3} {pos}{rot}")
        for c in children[i]:
            block(c, depth + 1)
        out.append(f"{pad}}}")

    block(0, 0)
    t = motion.num_frames
    out += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / motion.fps:.9g}"]
    cols = [motion.local_pos[:, 0] / scale]
    for i in written:
        cols.append(quat_to_euler(motion.local_quat[:, i], order))
    table = np.concatenate(cols, axis=1)
    out += [" ".join(f"{v:.9g}" for v in row) for row in table]
    path.write_text("\n".join(out) + "\n")
    return path


# Keypoint -> joint names of common BVH skeletons. Names are matched after dropping a
# "namespace:" prefix (mixamorig:Hips). The shoulder keypoint is the upper-arm joint (LeftArm),
# never the clavicle (LeftShoulder).
BVH_JOINT_MAPS: dict[str, dict[str, tuple[str, ...]]] = {
    "cmu": {  # CMU, Mixamo, LAFAN1, Truebones-style
        "pelvis": ("Hips",), "chest": ("Spine", "Spine1"), "neck": ("Neck", "Neck1"),
        **{f"{s}_{k}": tuple(f"{S}{n}" for n in names)
           for s, S in (("left", "Left"), ("right", "Right"))
           for k, names in (("hip", ("UpLeg",)), ("knee", ("Leg",)), ("ankle", ("Foot",)),
                            ("toe", ("ToeBase", "Toe", "Toes")), ("shoulder", ("Arm",)),
                            ("elbow", ("ForeArm",)), ("wrist", ("Hand",)))},
    },
    "biped": {  # 3ds Max Biped
        "pelvis": ("Bip01 Pelvis", "Bip01"), "chest": ("Bip01 Spine1", "Bip01 Spine"),
        "neck": ("Bip01 Neck",),
        **{f"{s}_{k}": (f"Bip01 {S} {n}",) for s, S in (("left", "L"), ("right", "R"))
           for k, n in (("hip", "Thigh"), ("knee", "Calf"), ("ankle", "Foot"), ("toe", "Toe0"),
                        ("shoulder", "UpperArm"), ("elbow", "Forearm"), ("wrist", "Hand"))},
    },
    "poser": {  # Poser / DAZ / SFU
        "pelvis": ("hip", "Hips"), "chest": ("chest", "abdomen"), "neck": ("neck",),
        **{f"{s}_{k}": (f"{p}{n}",) for s, p in (("left", "l"), ("right", "r"))
           for k, n in (("hip", "Thigh"), ("knee", "Shin"), ("ankle", "Foot"),
                        ("shoulder", "Shldr"), ("elbow", "ForeArm"), ("wrist", "Hand"))},
    },
}  # fmt: skip


def _bare(name: str) -> str:
    return name.rsplit(":", 1)[-1].lower()


def bvh_joint_map(skeleton: Skeleton, preset: str | None = None, source: str = "",
                  required: Sequence[str] = ()) -> dict[str, str]:
    """keypoint -> joint name for ``skeleton``: the named ``preset`` of :data:`BVH_JOINT_MAPS`,
    or the first whose ``required`` keypoints all exist. Raises naming what is missing."""
    by_bare = {_bare(n): n for n in skeleton.names}
    tried = {}
    for name in [preset] if preset else list(BVH_JOINT_MAPS):
        if name not in BVH_JOINT_MAPS:
            raise MotionFormatError(f"{source}: unknown skeleton map '{name}' "
                                    f"(known: {', '.join(BVH_JOINT_MAPS)})")
        found = {k: next((by_bare[_bare(c)] for c in cands if _bare(c) in by_bare), None)
                 for k, cands in BVH_JOINT_MAPS[name].items()}
        lacking = [k for k in required if found.get(k) is None]
        if not lacking:
            return {k: v for k, v in found.items() if v is not None}
        tried[name] = lacking
    raise MotionFormatError(
        f"{source}: unknown skeleton: no joint map fits ("
        + "; ".join(f"{n} lacks {', '.join(miss)}" for n, miss in tried.items())
        + f"); joints: {', '.join(skeleton.names)}; pass --joint-map")


"""Shared fixtures. ``shared_dir`` points at ../shared when it exists; tests that need it skip."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

# The suite compiles far more than it runs (a few steps per program): XLA's CPU backend at LLVM
# -O0 compiles about a quarter faster (tests/envs/test_tracking.py: 96 s -> 70 s on a 2-core
# CPU, cold cache). Set before JAX starts its backend; subprocesses (the CLI tests) inherit it.
_FLAG = "--xla_backend_optimization_level=0"
if _FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_FLAG}".strip()

# pytest-xdist runs test modules in parallel processes (pyproject's addopts): on a GPU each
# would otherwise take 75% of its memory at start.
if "PYTEST_XDIST_WORKER" in os.environ:
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import jax  # noqa: E402
import pytest  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"

# Tests that build the same program twice (train, then resume) compile it once: XLA's
# persistent cache keeps every executable that took over a second to compile.
jax.config.update("jax_compilation_cache_dir", str(REPO_ROOT / ".pytest_cache" / "xla"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "heavy(seconds): a module that runs for minutes (MJX and teacher compiles), "
        "about this long alone on the 2-core dev CPU; under xdist the longest start first")
    # xdist orders modules by their number of tests by default, which starts the few-test
    # modules that compile for minutes last (one then ran alone for minutes at the end of the
    # suite): collection order instead, which pytest_collection_modifyitems sets.
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Heavy modules (``pytestmark = pytest.mark.heavy(seconds)``) first, the longest first
    (the other workers fill in with light modules), then the rest in collection order."""
    def weight(item: pytest.Item) -> float:
        module = item.getparent(pytest.Module)
        mark = module.get_closest_marker("heavy") if module is not None else None
        return -float(mark.kwargs.get("seconds", mark.args[0] if mark.args else 1)) if mark else 0

    items.sort(key=weight)  # stable: each module's tests stay together and in their order


@pytest.fixture(scope="session")
def short_clip_files(tmp_path_factory) -> tuple[str, ...]:
    """Two built-in clips cut to 20 and 30 frames, written as motion files (``--motions``).

    The teacher and student loop tests train and evaluate on these (``tiny_teacher_run``): the
    evaluation plays each clip to its end, so short clips keep it short.
    """
    import dataclasses

    from ghost_jax.motion.builtin import builtin_clips
    from ghost_jax.motion.formats import save_canonical
    from ghost_jax.robots import load_robot

    root = tmp_path_factory.mktemp("short_clips")
    spec = load_robot("g1")
    files = []
    for clip, frames in zip(builtin_clips(spec)[:2], (20, 30), strict=True):
        short = dataclasses.replace(clip, root_pos=clip.root_pos[:frames],
                                    root_quat=clip.root_quat[:frames],
                                    joint_pos=clip.joint_pos[:frames])
        files.append(str(save_canonical(short, root / f"{clip.name}.npz", spec)))
    return tuple(files)


@pytest.fixture(scope="session")
def tiny_teacher_run(short_clip_files):
    """The teacher run config of the teacher and student loop tests, on ``short_clip_files``:
    4 envs x 4 steps = 16 env steps per iteration, 32-wide MLPs. One config, so the two tests
    lower the same teacher init and the persistent cache can compile it once: in one process,
    or when xdist's workers run the two modules one after the other (side by side, each
    compiles it)."""
    from ghost_jax.envs.config import TrackingConfig
    from ghost_jax.nets.actor_critic import NetworkConfig
    from ghost_jax.teacher.loop import RunConfig
    from ghost_jax.teacher.train import TeacherConfig

    teacher = TeacherConfig(
        num_envs=4, rollout_steps=4, num_epochs=1, num_minibatches=2, iterations_per_update=1,
        num_bins=4, network=NetworkConfig(kind="mlp", actor_hidden=(32,), critic_hidden=(32,)))
    return RunConfig(teacher=teacher, env=TrackingConfig(future_steps=(1,)),
                     motions=short_clip_files)


# What ``teacher_builds`` built in this process, by the repr of everything the builder reads.
_TEACHER_BUILDS: dict[str, Any] = {}


@pytest.fixture
def teacher_builds():
    """Teacher runs of one config share one env, one ``Teacher`` and one evaluator per process.

    ``jax.jit`` caches traces and executables per function: the teacher loop's second and later
    calls on one config (a resume, a sweep member trained on) then reuse the first call's
    update and evaluator instead of tracing them again (the update alone: 46 s on the 2-core CPU,
    which XLA's persistent cache does not save), as one long-running process would. The loop
    under test is unchanged: only ``build_env``, ``make_train`` and ``teacher_evaluator`` are
    memoised, by the repr of every argument they read (frozen configs), so a call with another
    config builds its own.
    """
    from ghost_jax.teacher import loop, sweep, train

    build_env, make_train, evaluator = loop.build_env, train.make_train, loop.teacher_evaluator

    def memo(key: str, build):
        if key not in _TEACHER_BUILDS:
            _TEACHER_BUILDS[key] = build()
        return _TEACHER_BUILDS[key]

    def cached_env(cfg, motions=None, num_envs=None):
        key = repr(("env", cfg.robot, cfg.motions, cfg.motion_fps, cfg.env, cfg.devices,
                    cfg.teacher.num_envs, motions, num_envs))
        return memo(key, lambda: build_env(cfg, motions, num_envs))

    def pinned(obj) -> int:  # an id that stays unique: the object is kept alive here
        return id(memo(f"id {id(obj)}", lambda: obj))

    def cached_teacher(cfg, env):
        return memo(repr(("teacher", cfg, pinned(env))), lambda: make_train(cfg, env))

    def cached_evaluator(env, teacher):
        return memo(repr(("evaluator", pinned(env), pinned(teacher))),
                    lambda: evaluator(env, teacher))

    with pytest.MonkeyPatch.context() as patch:  # its own: a test's monkeypatch.undo() keeps it
        patch.setattr(loop, "build_env", cached_env)
        patch.setattr(loop, "make_train", cached_teacher)
        patch.setattr(sweep, "make_train", cached_teacher)
        patch.setattr(loop, "teacher_evaluator", cached_evaluator)
        yield


def _require(path: Path, what: str) -> Path:
    if not path.exists():
        pytest.skip(f"{what} not found at {path}: it lives in ../shared, absent on a fresh clone")
    return path


@pytest.fixture(scope="session")
def reference_g1_dir() -> Path:
    """Menagerie's mesh-free G1 MJCF (../shared/reference/unitree_g1), the ground truth."""
    return _require(SHARED / "reference" / "unitree_g1", "the reference G1 MJCF")


@pytest.fixture(scope="session")
def shared_data_dir() -> Path:
    """Real motion data (../shared/data): g1_moves CSVs, fk_reference npz, GMT pickles."""
    return _require(SHARED / "data", "the shared motion data")

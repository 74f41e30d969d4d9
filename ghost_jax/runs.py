"""Run directories, shared by every training loop (teacher, latent, student).

A run directory holds ``config.json`` (its ``kind``: teacher configs predate the key and are
recognised by their ``teacher`` section), ``checkpoints/`` (orbax), ``metrics.csv`` and
TensorBoard events in ``tb/``. ``RunLog`` writes the last two and draws the console progress
bar, so each loop keeps only its own logic.
"""

from __future__ import annotations

import csv
import json
import re
import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from tensorboardX import SummaryWriter

from ghost_jax.motion.formats import motion_stem

Log = Callable[[str], None]
C = TypeVar("C")


class NonFiniteParams(RuntimeError):
    """The network parameters became NaN/inf; the newest checkpoint is the last good one."""


class UnusableCheckpoints(RuntimeError):
    """A run has checkpoints, but none can be read or has finite parameters."""


# What orbax/tensorstore raise for a checkpoint whose files are damaged (truncated, overwritten,
# partly deleted); a restore skips such a checkpoint, and lets anything else (OOM, I/O) through.
DAMAGED = (ValueError, KeyError, TypeError, IndexError, EOFError, FileNotFoundError)


@jax.jit
def params_finite(params: Any) -> jax.Array:
    """() bool: every leaf of the parameter pytree is finite (training loops stop otherwise)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(params)]))


def restore_newest(ckpt_dir: Path, tree: Any, valid: Callable[[Any], bool] | None = None,
                   log: Log = print, set_aside: bool = False) -> Any | None:
    """The newest usable checkpoint in ``ckpt_dir`` shaped like ``tree`` (None if there is none);
    ``restore_newest_step`` without the step."""
    found = restore_newest_step(ckpt_dir, tree, valid, log, set_aside)
    return None if found is None else found[1]


def restore_newest_step(ckpt_dir: Path, tree: Any, valid: Callable[[Any], bool] | None = None,
                        log: Log = print, set_aside: bool = False,
                        partial: bool = False) -> tuple[int, Any] | None:
    """(step, tree) of the newest usable checkpoint in ``ckpt_dir`` (None if there is none).

    ``tree`` holds arrays or ``jax.ShapeDtypeStruct``s (``jax.eval_shape``). Every leaf is
    restored onto this process's default device, whatever devices saved it (a run trained on a
    GPU loads on a CPU; data-parallel training re-shards after restoring).

    A checkpoint that cannot be read, or that ``valid`` rejects (e.g. non-finite parameters),
    is skipped with a note and the one before it is used. ``set_aside`` (for a resume, which
    will save again) moves skipped ones to ``<ckpt_dir>.skipped/`` so that new saves of those
    steps are not refused as older than them. Checkpoints that exist but none usable raise
    ``UnusableCheckpoints``. ``partial``: restore only the leaves ``tree`` names, as NumPy arrays
    (an export reads the actor out of a whole train state without a device).
    """
    ckpt_dir = Path(ckpt_dir).resolve()
    if not ckpt_dir.is_dir():
        return None
    if partial:
        as_numpy = jax.tree.map(lambda _: ocp.RestoreArgs(restore_type=np.ndarray), tree)
        args = ocp.args.PyTreeRestore(tree, restore_args=as_numpy, partial_restore=True)
    else:
        device = jax.sharding.SingleDeviceSharding(jax.devices()[0])
        args = ocp.args.StandardRestore(jax.tree.map(
            lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=device), tree))
    skipped: list[int] = []
    with ocp.CheckpointManager(ckpt_dir) as mgr:
        steps = sorted(mgr.all_steps(), reverse=True)
        restored = None
        for step in steps:
            try:
                candidate = mgr.restore(step, args=args)
            except DAMAGED as err:  # a damaged file; other errors (OOM, I/O) propagate
                why = f"unreadable ({type(err).__name__}: {str(err).splitlines()[0][:120]})"
            else:
                if valid is None or valid(candidate):
                    restored = (step, candidate)
                    break
                why = "non-finite parameters"
            log(f"note: checkpoint {step} in {ckpt_dir} skipped: {why}")
            skipped.append(step)
    if steps and restored is None:
        raise UnusableCheckpoints(f"{ckpt_dir}: none of the checkpoints {steps} is usable")
    if set_aside:
        aside = ckpt_dir.with_name(ckpt_dir.name + ".skipped")
        for step in skipped:
            aside.mkdir(exist_ok=True)
            target, n = aside / str(step), 1
            while target.exists():  # a step set aside before, saved again and damaged again
                target, n = aside / f"{step}.{n}", n + 1
            (ckpt_dir / str(step)).rename(target)
    return restored


def last_alive(candidates: Sequence[Any], ok: Callable[[Any], bool]) -> Any | None:
    """The first of ``candidates`` (newest first) whose arrays are not deleted (donated to a
    jitted update) and that ``ok`` accepts; None if none. An interrupted loop saves this one."""
    for tree in candidates:
        leaves = jax.tree.leaves(tree) if tree is not None else []
        alive = leaves and not any(getattr(x, "is_deleted", lambda: False)() for x in leaves)
        if alive and ok(tree):
            return tree
    return None


def check_out_dir(run_dir: Path, kind: str, resume: bool) -> None:
    """Refuse an ``--out`` that holds another kind of run, or, without ``resume``, a run that
    has checkpoints (training into it would mix two runs' checkpoints, config and logs)."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.json").exists():
        return
    found = run_kind(read_run_config(run_dir))
    if found != kind:
        raise ValueError(f"{run_dir}: holds a {found} run; choose another --out")
    ckpt = run_dir / "checkpoints"
    if not resume and ckpt.is_dir() and any(ckpt.iterdir()):
        raise ValueError(f"{run_dir}: already holds a {kind} run: pass --resume to continue "
                         "it, or choose another --out")


def check_positive(allow_zero: bool = False, **values: float | None) -> None:
    """ValueError naming every setting that is not > 0 (>= 0 with ``allow_zero``; None: not
    set, allowed)."""
    bad = [f"{k} = {v}" for k, v in values.items()
           if v is not None and not (v >= 0 if allow_zero else v > 0)]
    if bad:
        raise ValueError(f"must be {'>=' if allow_zero else '>'} 0: {', '.join(bad)}")


def resume_differences(saved: Mapping[str, Any], given: Mapping[str, Any],
                       prefix: str = "") -> list[str]:
    """``key: run <saved>, given <given>`` for every setting (nested dicts by dotted key) where
    a resumed run's ``config.json`` differs from what the command asked for."""
    out = []
    for k in sorted(set(saved) | set(given)):
        a, b = saved.get(k), given.get(k)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += resume_differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: run {json.dumps(a)}, given {json.dumps(b)}")
    return out


def resume_config(saved: C, given: C, to_dict: Callable[[C], dict], log: Log = print) -> C:
    """``saved`` (the run's config, the command's per-call settings applied), after noting
    where the command's settings differ from it (``resume_differences``)."""
    diffs = resume_differences(to_dict(saved), to_dict(given))
    if diffs:
        log("note: --resume continues with the run's config.json; where this command's "
            "settings (its flags or their defaults) differ, the run's are used: "
            + "; ".join(diffs))
    return saved


def read_run_config(run_dir: Path) -> dict:
    """``run_dir/config.json`` as a dict; a clear error when the directory is not a run."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: no such run directory")
    path = run_dir / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no config.json (not a run directory)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None


def run_kind(config: dict) -> str:
    """``teacher``, ``latent`` or ``student`` (teacher configs carry no ``kind`` key)."""
    if "kind" in config:
        return str(config["kind"])
    return "teacher" if "teacher" in config else "unknown"


def expect_kind(run_dir: Path, kind: str) -> dict:
    """The run's config, or a ValueError naming what the directory holds instead."""
    config = read_run_config(run_dir)
    found = run_kind(config)
    if found != kind:
        raise ValueError(f"{run_dir}: a {found} run, expected a {kind} run")
    return config


def compile_in_background(jitted: Any, *args: Any) -> Future:
    """Lower and compile ``jitted`` for the shapes and dtypes of ``args`` in a worker thread.

    Returns a future of the compiled function (call it with arrays of exactly those avals).
    XLA compiles release the GIL, so two programs compile at once while the caller goes on
    (compiles a second program, or trains).
    """
    specs = jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype, weak_type=getattr(x, "weak_type",
                                                                               False))
        if hasattr(x, "dtype") else x, args)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="compile")
    future = pool.submit(lambda: jitted.lower(*specs).compile())
    pool.shutdown(wait=False)
    return future


def file_tag(parts: Mapping[str, Any]) -> str:
    """``key<value>`` pairs joined by ``_``, in file-name characters (``friction_scale0.5``)."""
    text = "_".join(f"{k}{v:g}" if isinstance(v, float) else f"{k}{v}" for k, v in parts.items())
    return re.sub(r"[^A-Za-z0-9._+-]", "-", text)


def eval_file_name(motions: Sequence[str] = (), noise: float = 0.0) -> str:
    """``eval.json`` for the run's own clips without latent noise (what training writes and
    sim-to-sim compares with), else ``eval_<tag>.json`` (``eval_walk+2_noise0.2.json``), so an
    evaluation of other motions or under noise never replaces the run's result."""
    tag: dict[str, Any] = {}
    if motions:
        stem = motion_stem(Path(motions[0]))  # the clip's name
        tag[stem] = f"+{len(motions) - 1}" if len(motions) > 1 else ""
    if noise:
        tag["noise"] = float(noise)
    return f"eval_{file_tag(tag)}.json" if tag else "eval.json"


def write_eval(run_dir: Path, result: dict, iteration: int, env_steps: int,
               name: str = "eval.json", **extra: Any) -> dict:
    """Write an evaluation ``result`` (``mjx_eval.summarize`` format) as ``run_dir/name``
    (``eval_file_name``) with the run, its iteration and env steps (and ``extra`` fields);
    returns what it wrote."""
    result = {**result, "run": str(run_dir), "iteration": int(iteration),
              "env_steps": int(env_steps), **extra}
    (Path(run_dir) / name).write_text(json.dumps(result, indent=1))
    return result


def run_wall(row: Mapping[str, Any]) -> float:
    """A metrics row's wall-clock seconds over all the run's calls: ``run_wall_s``, or ``wall_s``
    in rows written before that column existed (CSV strings or numbers; 0 when neither)."""
    return float(row.get("run_wall_s") or row.get("wall_s") or 0.0)


def _rows_up_to(csv_path: Path, iteration: int | None) -> tuple[list[dict], int]:
    """The rows of ``metrics.csv`` up to ``iteration`` (all when None) and how many came after
    it; the file is rewritten without those (a resume drops what the lost updates logged)."""
    with csv_path.open(newline="") as f:
        reader = csv.DictReader(f)
        fields, rows = reader.fieldnames or [], list(reader)
    kept = [r for r in rows if iteration is None or float(r.get("iteration") or 0) <= iteration]
    if len(kept) < len(rows):
        tmp = csv_path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fields)
            writer.writeheader()
            writer.writerows(kept)
        tmp.replace(csv_path)
    return kept, len(rows) - len(kept)


class RunLog:
    """``metrics.csv`` + TensorBoard scalars + a rich progress bar + the checkpoint schedule
    and wall-clock budget of a training call, as a context manager.

    Args:
      run_dir: the run directory (``metrics.csv`` and ``tb/`` go there).
      name: the progress bar's label.
      total, first: updates in the whole run and the one this call starts from.
      resume: append to an existing ``metrics.csv`` (else start a new one); its last row's
        ``run_wall_s`` (the wall-clock of the earlier calls) starts this call's ``run_wall_s``.
      resumed_iteration: the iteration the resumed state holds: rows (and TensorBoard events)
        logged after it, by updates whose checkpoint was lost, are dropped.
      checkpoint_every: updates between checkpoints.
      max_minutes: wall-clock budget of this call, counted from ``t0`` (None: none).
      t0: ``time.time()`` at the start of the call (compiles count against the budget).
      log: where the stop message goes.
    """

    def __init__(self, run_dir: Path, name: str, total: int, first: int, resume: bool, *,
                 checkpoint_every: int, max_minutes: float | None, t0: float,
                 log: Log = print, resumed_iteration: int | None = None) -> None:
        self.total, self.checkpoint_every = total, checkpoint_every
        self.max_minutes, self.t0, self.log = max_minutes, t0, log
        self.csv_path = Path(run_dir) / "metrics.csv"
        self._new_csv = not (resume and self.csv_path.exists())
        purge = None
        if self._new_csv:  # a fresh log: TensorBoard events of an earlier call go too
            self.wall_before, purge = 0.0, 0
        else:
            kept, dropped = _rows_up_to(self.csv_path, resumed_iteration)
            self.wall_before = run_wall(kept[-1]) if kept else 0.0
            if dropped:  # TensorBoard forgets events from this step on (keyed by env_steps)
                purge = int(float(kept[-1]["env_steps"])) + 1 if kept else 0
        self._writer = SummaryWriter(str(Path(run_dir) / "tb"), purge_step=purge)
        self.interrupted = False  # Ctrl-C came: save and stop after the update in flight
        self._old_sigint: Any = None
        self._fields: list[str] | None = None
        self._bar = Progress(
            TextColumn(f"[bold]{name}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(), transient=False,
        )
        self._task = self._bar.add_task(name, total=total, completed=first, info="compiling...")

    def __enter__(self) -> RunLog:
        self._bar.__enter__()
        if threading.current_thread() is threading.main_thread():  # signals reach only it
            self._old_sigint = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._old_sigint is not None:
            signal.signal(signal.SIGINT, self._old_sigint)
        self._bar.__exit__(kind, err, tb)
        self._writer.close()

    def _on_sigint(self, signum: int, frame: Any) -> None:
        """The first Ctrl-C asks the loop to finish its update, save it and stop (the update's
        input buffers are donated, so stopping inside it could leave nothing to save); a
        second one interrupts at once."""
        if self.interrupted:
            raise KeyboardInterrupt
        self.interrupted = True
        self.log("interrupt: finishing this update, then saving (Ctrl-C again: stop now)")

    def write(self, row: dict[str, float], info: str) -> None:
        """One update's scalars (keyed by ``row["env_steps"]`` in TensorBoard) and bar text.

        The CSV's columns are the first row's (a resumed run keeps the file's header); later
        rows fill those columns.
        """
        for k, v in row.items():
            if np.isfinite(v):  # NaN marks "not measured this update" (e.g. eval/*)
                self._writer.add_scalar(k, v, row["env_steps"])
        if self._fields is None:
            if self._new_csv:
                self._fields = sorted(row)
                with self.csv_path.open("w", newline="") as f:
                    csv.DictWriter(f, self._fields).writeheader()
            else:  # a resumed run appends under the header it already has
                with self.csv_path.open(newline="") as f:
                    self._fields = next(csv.reader(f), None) or sorted(row)
        with self.csv_path.open("a", newline="") as f:
            csv.DictWriter(f, self._fields, extrasaction="ignore").writerow(row)
        self._bar.update(self._task, advance=1, info=info)

    def log_update(self, metrics: dict[str, Any], *, iteration: int, steps_per_iteration: int,
                   iterations: int, started: float, finished: float | None = None,
                   shown: tuple[tuple[str, str, str], ...],
                   extra: dict[str, float] | None = None) -> dict[str, float]:
        """Write one compiled update's row and return it.

        ``metrics`` holds (iterations,) arrays (other shapes, e.g. per-clip, are left out) and
        is averaged; the row adds iteration, env_steps, wall_s (this call's seconds, what the
        budget counts), run_wall_s (the run's seconds over all its calls: the x axis of a
        learning curve that spans resumes), steps_per_s (this update's ``iterations *
        steps_per_iteration`` over ``finished - started``, ``finished`` defaulting to now) and
        the ``extra`` scalars. ``shown``: (label, key, format) triples
        for the progress bar after steps/s (NaN values are left off).
        """
        row = {k: float(np.mean(np.asarray(v))) for k, v in metrics.items()
               if np.asarray(v).ndim == 1}
        now = time.time()
        finished = now if finished is None else finished
        row.update(iteration=iteration, env_steps=iteration * steps_per_iteration,
                   wall_s=now - self.t0, run_wall_s=self.wall_before + now - self.t0,
                   steps_per_s=iterations * steps_per_iteration / (finished - started))
        row.update(extra or {})
        info = "  ".join([f"{row['steps_per_s']:,.0f} steps/s",
                          *(f"{label} {row[key]:{fmt}}" for label, key, fmt in shown
                            if np.isfinite(row.get(key, np.nan)))])
        self.write(row, info)
        return row

    def save_last(self, mgr: ocp.CheckpointManager, candidates: Sequence[Any],
                  ok: Callable[[Any], bool], tree: Callable[[Any], Any]) -> None:
        """After a second Ctrl-C: save ``tree`` of the newest live, accepted state of
        ``candidates`` (``last_alive``) unless that iteration is saved already, and wait; or
        say that nothing newer was saved (the interrupt came inside an update, whose input
        was donated)."""
        last = last_alive(candidates, ok)
        if last is None:
            self.log(f"interrupted inside an update: nothing newer than checkpoint "
                     f"{mgr.latest_step()} saved; continue with --resume")
            return
        iteration = int(last.iteration)
        if mgr.latest_step() != iteration:
            mgr.save(iteration, args=ocp.args.StandardSave(tree(last)), force=True)
        mgr.wait_until_finished()
        self.log(f"interrupted: checkpoint {iteration} saved; continue with --resume")

    def out_of_time(self) -> bool:
        """The call's wall-clock budget is spent."""
        return self.max_minutes is not None and time.time() - self.t0 > 60 * self.max_minutes

    def save_or_stop(self, mgr: ocp.CheckpointManager, update: int, iteration: int,
                     tree: Any, out_of_time: bool | None = None) -> bool:
        """Save ``tree`` as checkpoint ``iteration`` when due (every ``checkpoint_every``
        updates, after the last one, when the budget is spent or after a Ctrl-C); True: stop
        (budget spent or ``interrupted``; the loop then raises ``KeyboardInterrupt``).

        ``out_of_time``: the caller's reading of ``out_of_time()`` for this update (so that
        what it did for a final update and this stop agree); None reads it now.
        """
        out_of_time = self.out_of_time() if out_of_time is None else out_of_time
        stop = out_of_time or self.interrupted
        if (update + 1) % self.checkpoint_every == 0 or update + 1 == self.total or stop:
            mgr.save(iteration, args=ocp.args.StandardSave(tree))
        if self.interrupted:
            mgr.wait_until_finished()
            self.log(f"interrupted: checkpoint {iteration} saved; continue with --resume")
        elif out_of_time:
            self.log(f"stopping at the {self.max_minutes} min budget (iteration {iteration}); "
                     "continue with --resume")
        return stop

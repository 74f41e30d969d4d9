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
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from types import TracebackType
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from tensorboardX import SummaryWriter

from ghost_jax.motion.formats import motion_stem

Log = Callable[[str], None]


class NonFiniteParams(RuntimeError):
    """The network parameters became NaN/inf; the newest checkpoint is the last good one."""


@jax.jit
def params_finite(params: Any) -> jax.Array:
    """() bool: every leaf of the parameter pytree is finite (training loops stop otherwise)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(params)]))


def restore_newest(ckpt_dir: Path, tree: Any) -> Any | None:
    """The newest checkpoint in ``ckpt_dir`` shaped like ``tree`` (None if there is none).

    ``tree`` holds arrays or ``jax.ShapeDtypeStruct``s (``jax.eval_shape``). Every leaf is
    restored onto this process's default device, whatever devices saved it (a run trained on a
    GPU loads on a CPU; data-parallel training re-shards after restoring).
    """
    if not Path(ckpt_dir).is_dir():
        return None
    device = jax.sharding.SingleDeviceSharding(jax.devices()[0])
    target = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=device), tree)
    with ocp.CheckpointManager(Path(ckpt_dir).resolve()) as mgr:
        step = mgr.latest_step()
        if step is None:
            return None
        return mgr.restore(step, args=ocp.args.StandardRestore(target))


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


def _last_run_wall(csv_path: Path) -> float:
    """``run_wall`` of the last row of ``metrics.csv``; 0 for a file with no rows."""
    with csv_path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return run_wall(rows[-1]) if rows else 0.0


class RunLog:
    """``metrics.csv`` + TensorBoard scalars + a rich progress bar + the checkpoint schedule
    and wall-clock budget of a training call, as a context manager.

    Args:
      run_dir: the run directory (``metrics.csv`` and ``tb/`` go there).
      name: the progress bar's label.
      total, first: updates in the whole run and the one this call starts from.
      resume: append to an existing ``metrics.csv`` (else start a new one); its last row's
        ``run_wall_s`` (the wall-clock of the earlier calls) starts this call's ``run_wall_s``.
      checkpoint_every: updates between checkpoints.
      max_minutes: wall-clock budget of this call, counted from ``t0`` (None: none).
      t0: ``time.time()`` at the start of the call (compiles count against the budget).
      log: where the stop message goes.
    """

    def __init__(self, run_dir: Path, name: str, total: int, first: int, resume: bool, *,
                 checkpoint_every: int, max_minutes: float | None, t0: float,
                 log: Log = print) -> None:
        self.total, self.checkpoint_every = total, checkpoint_every
        self.max_minutes, self.t0, self.log = max_minutes, t0, log
        self.csv_path = Path(run_dir) / "metrics.csv"
        self._writer = SummaryWriter(str(Path(run_dir) / "tb"))
        self._new_csv = not (resume and self.csv_path.exists())
        self.wall_before = 0.0 if self._new_csv else _last_run_wall(self.csv_path)
        self._fields: list[str] | None = None
        self._bar = Progress(
            TextColumn(f"[bold]{name}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(), transient=False,
        )
        self._task = self._bar.add_task(name, total=total, completed=first, info="compiling...")

    def __enter__(self) -> RunLog:
        self._bar.__enter__()
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._bar.__exit__(kind, err, tb)
        self._writer.close()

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

    def out_of_time(self) -> bool:
        """The call's wall-clock budget is spent."""
        return self.max_minutes is not None and time.time() - self.t0 > 60 * self.max_minutes

    def save_or_stop(self, mgr: ocp.CheckpointManager, update: int, iteration: int,
                     tree: Any, out_of_time: bool | None = None) -> bool:
        """Save ``tree`` as checkpoint ``iteration`` when due (every ``checkpoint_every``
        updates, after the last one, or when the budget is spent); True: budget spent, stop.

        ``out_of_time``: the caller's reading of ``out_of_time()`` for this update (so that
        what it did for a final update and this stop agree); None reads it now.
        """
        out_of_time = self.out_of_time() if out_of_time is None else out_of_time
        if (update + 1) % self.checkpoint_every == 0 or update + 1 == self.total or out_of_time:
            mgr.save(iteration, args=ocp.args.StandardSave(tree))
        if out_of_time:
            self.log(f"stopping at the {self.max_minutes} min budget (iteration {iteration}); "
                     "continue with --resume")
        return out_of_time

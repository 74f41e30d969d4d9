"""A training call's log: ``metrics.csv``, TensorBoard scalars in ``tb/``, the console progress
bar, the checkpoint schedule and the wall-clock budget (``RunLog``), shared by the teacher and
student loops. The run directory's other rules live in :mod:`ghost_jax.runs`. In a
multi-process run only process 0 writes files (``ghost_jax.distributed.is_primary``); the
others keep the schedule and take part in the saves.
"""

from __future__ import annotations

import csv
import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import orbax.checkpoint as ocp
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from tensorboardX import SummaryWriter

from ghost_jax.distributed import is_primary
from ghost_jax.runs import Log, last_alive


def run_wall(row: Mapping[str, Any]) -> float:
    """A metrics row's wall-clock seconds over all the run's calls: ``run_wall_s``, or ``wall_s``
    in rows written before that column existed (CSV strings or numbers; 0 when neither)."""
    return float(row.get("run_wall_s") or row.get("wall_s") or 0.0)


def update_row(metrics: Mapping[str, Any], *, iteration: int, steps_per_iteration: int,
               iterations: int, update_s: float, wall_s: float, run_wall_s: float
               ) -> dict[str, float]:
    """One update's metrics.csv row: each (iterations,) array of ``metrics`` averaged (other
    shapes, e.g. per-clip, left out), then iteration, env_steps, wall_s, run_wall_s and
    steps_per_s (``iterations * steps_per_iteration`` over ``update_s``)."""
    row = {k: float(np.mean(np.asarray(v))) for k, v in metrics.items()
           if np.asarray(v).ndim == 1}
    row.update(iteration=iteration, env_steps=iteration * steps_per_iteration, wall_s=wall_s,
               run_wall_s=run_wall_s, steps_per_s=iterations * steps_per_iteration / update_s)
    return row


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
        self.primary = is_primary()  # the others write nothing
        self._new_csv = not (resume and self.csv_path.exists())
        purge = None
        if self._new_csv or not self.primary:  # a fresh log: earlier TensorBoard events go too
            self.wall_before, purge = 0.0, 0
        else:
            kept, dropped = _rows_up_to(self.csv_path, resumed_iteration)
            self.wall_before = run_wall(kept[-1]) if kept else 0.0
            if dropped:  # TensorBoard forgets events from this step on (keyed by env_steps)
                purge = int(float(kept[-1]["env_steps"])) + 1 if kept else 0
        self._writer = (SummaryWriter(str(Path(run_dir) / "tb"), purge_step=purge)
                        if self.primary else None)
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
        if self._writer is not None:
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
        if not self.primary:
            self._bar.update(self._task, advance=1, info=info)
            return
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
        """Write one compiled update's row (``update_row``) and return it.

        wall_s is this call's seconds (what the budget counts), run_wall_s the run's seconds
        over all its calls (the x axis of a learning curve that spans resumes), steps_per_s
        over ``finished - started`` (``finished`` defaulting to now); the ``extra`` scalars
        are added. ``shown``: (label, key, format) triples for the progress bar after steps/s
        (NaN values are left off).
        """
        now = time.time()
        finished = now if finished is None else finished
        row = update_row(metrics, iteration=iteration, steps_per_iteration=steps_per_iteration,
                         iterations=iterations, update_s=finished - started,
                         wall_s=now - self.t0, run_wall_s=self.wall_before + now - self.t0)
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

"""Plot teacher learning curves vs wall-clock from result JSONs: MJX evaluation success and
completion (the ``eval/*`` points of runs that evaluated during training), training episodes
not failing, and E_mpkpe. The x axis is the run's wall-clock over all its calls, or with
``--x env_steps`` the env steps (to set runs of different cards side by side: learning per
sample, not speed).

Usage: python -m experiments.plot_curves RECORD.json [RECORD.json ...] --out PNG [--x env_steps]
Each JSON is a record written by a GPU teacher run (its "curve" list of per-update rows).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from ghost_jax.run_log import run_wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("records", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("experiments/results/teacher_curves.png"))
    parser.add_argument("--x", choices=("wall", "env_steps"), default="wall")
    args = parser.parse_args(argv)
    xlabel = ("wall-clock (min, compile included)" if args.x == "wall"
              else "env steps (millions)")
    fig, (ax_succ, ax_fail, ax_err) = plt.subplots(1, 3, figsize=(14, 3.8))
    for path in args.records:
        rec = json.loads(path.read_text())
        curve = rec["curve"]
        if args.x == "wall":
            xs = [run_wall(r) / 60 for r in curve]  # the run's, over all its calls
        else:
            xs = [r["env_steps"] / 1e6 for r in curve]
        label = f"{rec['network']} {path.stem} ({rec['device']})"
        evals = [(m, r["eval/success"]) for m, r in zip(xs, curve, strict=True)
                 if r.get("eval/success") is not None]
        if evals:
            ax_succ.plot(*zip(*evals, strict=True), marker="o", label=f"success, {label}")
        done = [(m, r["eval/completion"]) for m, r in zip(xs, curve, strict=True)
                if r.get("eval/completion") is not None]
        if done:  # the played fraction of the clips: graded where success is still 0
            ax_succ.plot(*zip(*done, strict=True), marker=".", linestyle="--",
                         label=f"completion, {label}")
        ax_fail.plot(xs, [1 - r["episode/failure_rate"] for r in curve], label=label)
        ax_err.plot(xs, [r["env/error/mpkpe"] for r in curve], label=label)
    ax_succ.set(xlabel=xlabel,
                ylabel="success / completion (MJX, all clips)", ylim=(-0.02, 1.02),
                title="evaluation success")
    ax_fail.set(xlabel=xlabel, ylabel="1 - episode failure rate",
                ylim=(0, 1.02), title="training episodes not failing")
    ax_err.set(xlabel=xlabel, ylabel="E_mpkpe (m)",
               title="mean tracked-body error (training)")
    ax_fail.legend(fontsize=6, loc="best")
    if ax_succ.lines:
        ax_succ.legend(fontsize=6, loc="best")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

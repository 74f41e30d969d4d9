"""Evaluation reports: the result as JSON and a one-page PNG summary (matplotlib, Agg).

The PNG has per-clip success bars (labelled with E_mpkpe) and E_mpkpe over time for the worst
clips (failed first, then by mean error), with the 0.5 m failure line. The curves come from the
result's ``series`` (``mujoco_sim.evaluate_mujoco`` stores them); without it only the bars are
drawn, so an MJX ``eval.json`` works too.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ghost_jax.eval.metrics import FAIL_MPKPE
from ghost_jax.runs import file_tag

if TYPE_CHECKING:
    from ghost_jax.eval.mujoco_sim import Perturbation


def _metrics_text(r: dict) -> str:
    return (f"success {r['success']:.3f}  E_mpjpe {r['e_mpjpe']:.3f} rad  "
            f"E_mpkpe {r['e_mpkpe']:.3f} m"
            + (f"  completion {r['completion']:.3f}" if "completion" in r else ""))


def result_lines(result: dict, label: str = "overall", where: str = "") -> list[str]:
    """Console lines of a ``summarize`` result: one per clip (success, errors, steps and, with
    ``series``, the termination cause), one per category when there are several, then
    ``label: ...`` (``where`` appended in parentheses)."""
    series = result.get("series") or {}
    lines = []
    for name, r in result["clips"].items():
        cause = (series.get(name) or {}).get("cause")
        lines.append(f"{name:32s} success {r['success']:.0f}  E_mpjpe {r['e_mpjpe']:.3f} rad  "
                     f"E_mpkpe {r['e_mpkpe']:.3f} m  ({r['steps']} steps"
                     + (f", {cause.split('/')[-1]})" if cause else ")"))
    categories = result.get("per_category") or {}
    if len(categories) > 1:
        for cat, r in categories.items():
            head = f"{cat} ({r['clips']} clips)"
            lines.append(f"{head:32s} {_metrics_text(r)}")
    lines.append(f"{label}: {_metrics_text(result['overall'])}" + (f"  ({where})" if where else ""))
    return lines


def worst_clips(result: dict, k: int = 3) -> list[str]:
    """Names of the ``k`` worst clips: failures first, then the highest mean E_mpkpe."""
    clips = result["clips"]
    return sorted(clips, key=lambda n: (clips[n]["success"], -clips[n]["e_mpkpe"]))[:k]


def plot_summary(result: dict, path: str | os.PathLike, worst: int = 3) -> Path:
    """Write the PNG summary of ``result`` (``summarize`` format) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    clips = result["clips"]
    names = list(clips)
    series = result.get("series") or {}
    fig, axes = plt.subplots(1, 2 if series else 1, figsize=(13 if series else 7, 4.8),
                             squeeze=False)
    ax = axes[0, 0]
    success = np.array([clips[n]["success"] for n in names])
    colors = ["tab:green" if s > 0 else "tab:red" for s in success]
    bars = ax.bar(range(len(names)), np.maximum(success, 0.03), color=colors)
    for bar, n in zip(bars, names, strict=True):
        ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height() + 0.02,
                f"{clips[n]['e_mpkpe']:.3f} m\n{clips[n]['steps']} st", ha="center",
                va="bottom", fontsize=7)
    ax.set_xticks(range(len(names)), names, rotation=40, ha="right", fontsize=8)
    ax.set_ylim(0, 1.35)
    ax.set_ylabel("success")
    o = result["overall"]
    ax.set_title(f"success {o['success']:.2f}  E_mpkpe {o['e_mpkpe']:.3f} m  "
                 f"E_mpjpe {o['e_mpjpe']:.3f} rad", fontsize=9)
    if series:
        ax = axes[0, 1]
        dt = float(result.get("control_dt", 0.02))
        for n in worst_clips(result, worst):
            if n not in series:
                continue
            y = np.asarray(series[n]["mpkpe"])
            cause = series[n].get("cause")
            label = f"{n} ({cause.split('/')[-1]})" if cause else n
            ax.plot(np.arange(1, len(y) + 1) * dt, y, label=label)
        ax.axhline(FAIL_MPKPE, color="k", ls="--", lw=0.8, label="failure (0.5 m)")
        ax.set_xlabel("time, s")
        ax.set_ylabel("E_mpkpe, m")
        ax.set_title(f"worst {worst} clips", fontsize=9)
        ax.legend(fontsize=7)
    perturbed = result.get("perturbed") or {}
    title = f"{result.get('sim', 'mjx')} evaluation"
    if "mjx_overall" in result:
        m = result["mjx_overall"]
        title += (f"  (MJX: success {m['success']:.2f}, E_mpkpe {m['e_mpkpe']:.3f} m)")
    if perturbed:
        title += "  perturbed: " + ", ".join(f"{k}={v}" for k, v in perturbed.items())
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report_name(perturb: Perturbation) -> str:
    """``sim2sim`` for the unperturbed evaluation, else ``sim2sim_<changed settings>_seed<k>``
    (``sim2sim_friction_scale0.5_seed0``), so reports of different perturbations sit side by
    side."""
    changed = perturb.changed()
    return f"sim2sim_{file_tag({**changed, 'seed': perturb.seed})}" if changed else "sim2sim"


def write_report(result: dict, out_dir: str | os.PathLike, name: str = "sim2sim"
                 ) -> dict[str, Path]:
    """Write ``out_dir/{name}.json`` (the result) and ``out_dir/{name}.png``; returns both."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / f"{name}.json"
    json_path.write_text(json.dumps(result, indent=1))
    png = plot_summary(result, out / f"{name}.png")
    return {"json": json_path, "png": png}


__all__ = ["plot_summary", "report_name", "result_lines", "worst_clips", "write_report"]

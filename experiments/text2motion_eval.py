"""Text-to-motion evaluation record: ``ghost-jax eval text2motion`` on a trained generator, with
the generator's and the evaluator's provenance and the headline figures pulled out.

Runs the protocol (``ghost_jax.eval.text_motion.protocol``) on the held-out fold the evaluator
was trained without, writes the full result to ``RUN/eval_text2motion.json`` (``--result``) and
the record to ``experiments/results/text2motion_eval.json`` (``--out``). The record says which
of two protocols the generator ran under: trained with the evaluator's ``--test-fold``, the
held-out clips are new to it (motion and words: generalisation to unseen motion); trained on
every clip, it saw their motion under the training captions and only the EVAL paraphrases are
new (held-out paraphrases). The evaluator never saw the held-out clips in either.

    python -m experiments.text2motion_eval --run runs/t2m --evaluator runs/evaluator \\
        --motions stand ... .data/gmt/walk_stand.pkl
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments.records import provenance, write_record

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "text2motion_eval.json"
DATA_NOTE = ("Captions written for this project from contact sheets of the clips rendered with "
             "the project's renderer (ghost_jax/data/captions), 61 clips: 6 built-in, 47 "
             "g1_moves, 8 GMT; queries are the held-out clips' EVAL paraphrases (never trained "
             "on by generator or evaluator). Not HumanML3D: RoboGhost's 0.641 R@1 is on "
             "another dataset and is not comparable.")


def figures(result: dict[str, Any]) -> dict[str, Any]:
    """The headline numbers of a protocol result."""
    ret = result["retrieval"]
    gen, real = ret["generated"]["recall"], ret["real_matched"]["recall"]
    ratio = gen["R@1"] / real["R@1"] if real["R@1"] else None
    ci = ("value", "ci_low", "ci_high", "boot_mean")
    phys = result["physics"]
    return {
        "R_at_k": {"generated": gen, "real_vs_real_ceiling": real,
                   "real_all_windows": ret["real_all"]["recall"],
                   "chance": ret["generated"]["chance"]},
        "R1_generated_over_ceiling": ratio, "goal_R1_ratio": 0.9,
        "fid": {k: result["fid"].get(k) for k in ci},
        "kid": {k: result["kid"].get(k) for k in ci},
        "fid_real_vs_real_split": result["fid_real_split"],
        "diversity": result["diversity"], "multimodality": result["multimodality"],
        "foot_skating": {s: {k: v for k, v in phys[s].items() if k.startswith("skate")
                             or k == "contact_share"} for s in ("real", "generated")},
        "jerk": {s: {k: v for k, v in phys[s].items() if k.startswith("jerk")}
                 for s in ("real", "generated")},
    }


def _read(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.is_file() else {}


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    from ghost_jax.cli.text_eval import EvalText2Motion, run_eval_text2motion
    from ghost_jax.conditioning.text2motion.evaluator_adapter import load_generator

    p = argparse.ArgumentParser(prog="python -m experiments.text2motion_eval",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--run", type=Path, required=True)
    p.add_argument("--evaluator", type=Path, required=True)
    p.add_argument("--captions", type=Path, default=Path("ghost_jax/data/captions/captions.json"))
    p.add_argument("--motions", nargs="*", default=[])
    p.add_argument("--samples-per-text", type=int, default=3)
    p.add_argument("--num-boot", type=int, default=200)
    p.add_argument("--guidance", type=float, default=2.5)
    p.add_argument("--sample-steps", type=int, default=None,
                   help="DDIM steps (default: the run's)")
    p.add_argument("--result", type=Path, default=None,
                   help="protocol result JSON (default: RUN/eval_text2motion.json)")
    p.add_argument("--device", default="2-core dev CPU" if os.cpu_count() == 2 else None)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    argv_list = list(sys.argv[1:] if argv is None else argv)
    args = p.parse_args(argv_list)
    result_path = args.result or args.run / "eval_text2motion.json"
    cmd = EvalText2Motion(run=str(args.run), evaluator=args.evaluator, captions=args.captions,
                          motions=tuple(args.motions), out=result_path,
                          samples_per_text=args.samples_per_text, num_boot=args.num_boot)
    loader = functools.partial(load_generator, guidance=args.guidance,
                               num_steps=args.sample_steps)
    run_eval_text2motion(cmd, load_generator=loader)
    result = json.loads(result_path.read_text())
    t2m, ev = _read(args.run / "config.json"), _read(args.evaluator / "config.json")
    rows = (args.run / "metrics.csv").read_text().splitlines()
    held = t2m.get("data", {}).get("held_out_clips")
    last = dict(zip(rows[0].split(","), rows[-1].split(","), strict=True)) if len(rows) > 1 \
        else {}
    record = {
        "device": args.device, **provenance("experiments.text2motion_eval", argv_list),
        "data": DATA_NOTE,
        "split": {**ev.get("split", {}), "rule": "by clip, k-fold; one fold evaluated"},
        "generator": {"run": str(args.run), "steps": int(float(last.get("iteration", 0))),
                      "train_loss": float(last.get("loss", "nan")),
                      "held_out_loss": float(last.get("held_out", "nan")),
                      "wall_s": float(last.get("run_wall_s", "nan")),
                      "model": t2m.get("model"), "held_out_clips": held,
                      "guidance": args.guidance,
                      "sample_steps": args.sample_steps or (t2m.get("model") or {}).get(
                          "sample_steps")},
        "protocol": ("held-out clips: the generator never saw the test clips" if held else
                     "held-out paraphrases: the generator was trained on every clip with its "
                     "TRAIN captions; the test clips' EVAL paraphrases (the queries) are new to "
                     "it, their motion is not; the evaluator never saw the test clips"),
        "evaluator": {"dir": str(args.evaluator), "train_clips": len(ev.get("train_clips", [])),
                      "metrics_tail": _read(args.evaluator / "metrics.json")[-1:]
                      if (args.evaluator / "metrics.json").is_file() else None},
        "figures": figures(result),
        "result": result,
    }
    write_record(args.out, record)
    print(f"wrote {args.out}")
    return record


if __name__ == "__main__":
    main()

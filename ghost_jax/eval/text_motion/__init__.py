"""Text-to-motion evaluation that cannot flatter: a clip-split TMR-style evaluator, retrieval
with chance and real ceilings, FID/KID with intervals, diversity, multimodality, and
evaluator-free foot skating and jerk. See ``protocol`` for the protocol, ``metrics`` for the
definitions."""

from ghost_jax.eval.text_motion.data import (
    CaptionError,
    Segment,
    WindowConfig,
    as_segments,
)
from ghost_jax.eval.text_motion.model import EncoderConfig, TextMotionEvaluator, TrainConfig
from ghost_jax.eval.text_motion.protocol import (
    GenerateFn,
    ProtocolConfig,
    real_motion_generator,
    run_protocol,
)
from ghost_jax.eval.text_motion.training import (
    fit_evaluator,
    load_evaluator,
    save_evaluator,
    train_evaluator,
)
from ghost_jax.motion.splits import check_disjoint, kfold_clips, train_test_clips

__all__ = [
    "CaptionError", "EncoderConfig", "GenerateFn", "ProtocolConfig", "Segment",
    "TextMotionEvaluator", "TrainConfig", "WindowConfig", "as_segments", "check_disjoint",
    "fit_evaluator", "kfold_clips", "load_evaluator", "real_motion_generator", "run_protocol",
    "save_evaluator", "train_evaluator", "train_test_clips",
]

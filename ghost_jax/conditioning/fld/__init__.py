"""FLD: periodic autoencoder, Fourier latent dynamics, skill samplers, and the FLD encoder.

``model`` (network, FFT parameters, propagation loss), ``features`` (state per frame),
``train`` (optax, ``make_train``), ``run`` (run directories), ``predict`` (the motion
prediction protocol and baselines), ``gmm`` / ``samplers`` (skill samplers over θ),
``encoder`` (the ``Encoder`` and the online fallback), ``latent_plot`` (``fld inspect``).
"""

from ghost_jax.conditioning.fld.encoder import FLDEncoder, FLDEncoderParams, fallback_update
from ghost_jax.conditioning.fld.model import PAE, PeriodicParams, fft_parameters, fld_loss
from ghost_jax.conditioning.fld.train import FLDParams, FLDTrainConfig, make_train

__all__ = [
    "PAE",
    "FLDEncoder",
    "FLDEncoderParams",
    "FLDParams",
    "FLDTrainConfig",
    "PeriodicParams",
    "fallback_update",
    "fft_parameters",
    "fld_loss",
    "make_train",
]

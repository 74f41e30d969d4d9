"""ghost_jax: JAX/MJX whole-body control of the Unitree G1 from text, audio and motion latents."""

__version__ = "0.1.0"

"""NumPy-only inference of the distilled student (diffusion or MLP); no JAX in this module.

The math mirrors ``ghost_jax.student`` (B batch, L latent, P proprio history, A action, W width):

* proprio normalisation: the raw history becomes ``(proprio − mean) / std`` with the student's
  running statistics (``"student/proprio_norm/mean"`` and ``".../std"``, (P,) each, as
  ``dagger.normalize_proprio``); parameters without them (files from before proprio
  normalisation, whose students saw raw proprio) get the identity;
* condition: ``cond (B, C) = concat(LatentMLP(latent) (B, 64), normalised proprio (B, P))``,
  the ``LatentMLP`` a one-hidden-layer ELU MLP (``student_condition``);
* ``DiffusionStudent`` (``AdaLNDenoiser``, x0-prediction):
  ``y = TimestepEmbed(t) + cond_proj(cond)``, ``x = in_proj(x_t)``, per block
  ``x ← x + gate·fc_1(SiLU(fc_0(LN(x)·(1 + scale) + shift)))`` with
  ``(shift, scale, gate) = adaln(SiLU(y))``, then ``out(LN(x)·(1 + scale_f) + shift_f)``;
  LayerNorms have no affine parameters (ε = 1e-6), so ``LN(x)·(1 + scale) + shift`` is an
  affine LayerNorm with per-sample scale and bias;
* k-step DDIM with η = 0 over the cosine schedule (``ghost_jax.student.sampler``): from the
  given x_T, ``x_{t'} = c_x·x_t + c_0·x0_hat`` with ``c_x = √(1−ᾱ_{t'})/√(1−ᾱ_t)`` and
  ``c_0 = √ᾱ_{t'} − c_x·√ᾱ_t`` (the x0 → ε → x_{t'} identities folded), and the last step
  returns x0_hat itself;
* content + style (RoboPerform, ``style_dim`` S > 0): block i's modulations read
  ``SiLU(y + α·style_i(style))`` instead of ``SiLU(y)`` (the final layer keeps ``SiLU(y)``),
  ``style`` (B, S) the audio (or motion) latent, α the style strength (0: the content-only
  student exactly); ``content=False`` students see a zero content latent;
* ``MLPStudent``: ``cond`` -> ELU MLP -> action (``noise`` is ignored).

Speed at batch 1: everything that does not depend on x_t is computed outside the step loop.
At build time: the DDIM timesteps and coefficients, the k timestep embeddings
``TimestepEmbed(t_i)`` (k, W), and every ``adaln`` bias with the ``1 +`` of its scale folded
in. Per call: the condition once, then each ``adaln`` layer's modulations of all k steps in one
matmul (one (W, 3W) kernel at a time: one fused (W, 3·W·depth + 2·W) kernel was slower on
the CPU, its 3.7 MB falling out of cache and tripping OpenBLAS threading).

Parameters arrive flat as ``flatten_params`` writes them, under ``"student/"``
(``student_params(variables, proprio_norm)``), e.g. ``"student/denoiser/block_0/adaln/kernel"``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np

from ghost_jax.diffusion_numbers import cosine_alphas_cumprod, ddim_timesteps
from ghost_jax.export.numpy_policy import ACTIVATIONS, _layer_norm, mlp, unflatten
from ghost_jax.export.policy_file import flatten_params

Array = np.ndarray
PREFIX = "student"
NORM = "proprio_norm"  # "student/proprio_norm/{mean,std}": the proprio running statistics
MAX_PERIOD = 10000.0  # ghost_jax.student.denoiser.timestep_embedding
_ELU, _SILU = ACTIVATIONS["elu"], ACTIVATIONS["silu"]


# --------------------------------------------------------------------------- schedule, DDIM
def ddim_coefficients(alphas_cumprod: Array, timesteps: Array) -> Array:
    """(k−1, 2) float32 ``(c_x, c_0)`` of the η = 0 steps t_i -> t_{i+1} (module docstring).

    ᾱ is rounded to float32 first, as the JAX schedule stores it.
    """
    ab = np.asarray(alphas_cumprod, np.float32).astype(np.float64)
    a, a_next = ab[timesteps[:-1]], ab[timesteps[1:]]
    c_x = np.sqrt(1.0 - a_next) / np.sqrt(1.0 - a)
    return np.stack([c_x, np.sqrt(a_next) - c_x * np.sqrt(a)], axis=-1).astype(np.float32)


def timestep_embedding(t: Array, dim: int = 256, max_period: float = MAX_PERIOD) -> Array:
    """Sinusoidal features (..., dim) = [cos(t·f_k), sin(t·f_k)] of timesteps t (...), float32."""
    half = dim // 2
    freqs = np.exp(np.float32(-math.log(max_period)) * np.arange(half, dtype=np.float32)
                   / np.float32(half))
    args = np.asarray(t, np.float32)[..., None] * freqs
    return np.concatenate([np.cos(args), np.sin(args)], axis=-1)


# --------------------------------------------------------------------------- the student
@dataclasses.dataclass(frozen=True)
class StudentArch:
    """What the flat parameters do not say: the student's kind, sizes and sampler.

    Attributes:
      action_dim: A.
      kind: ``diffusion`` (``DiffusionStudent`` + DDIM) or ``mlp`` (``MLPStudent``).
      width, depth: denoiser width W and number of blocks (checked against the parameters).
      diffusion_steps: T of the cosine schedule; ddim_steps: k sampling steps.
      freq_dim: sinusoidal timestep features of ``TimestepEmbed``.
      style_dim: S, width of the style latent (0: a content-only student).
      style_strength: the default α of the style injection.
      content: whether the content latent is seen (False: zeros, as trained).
    """

    action_dim: int
    kind: Literal["diffusion", "mlp"] = "diffusion"
    width: int = 256
    depth: int = 4
    diffusion_steps: int = 50
    ddim_steps: int = 2
    freq_dim: int = 256
    style_dim: int = 0
    style_strength: float = 1.0
    content: bool = True

    @classmethod
    def from_config(cls, cfg: Any, action_dim: int, **overrides: Any) -> StudentArch:
        """From a ``ghost_jax.student.dagger.StudentConfig`` (duck-typed: no JAX import); a
        styled student's ``style_dim`` comes in ``overrides`` (the config does not hold it)."""
        fields = dict(kind=cfg.kind, width=cfg.width, depth=cfg.depth,
                      diffusion_steps=cfg.diffusion_steps, ddim_steps=cfg.ddim_steps,
                      style_strength=float(getattr(cfg, "style_strength", 1.0)),
                      content=bool(getattr(cfg, "content", True)))
        return cls(action_dim=action_dim, **{**fields, **overrides})


def student_params(variables: Mapping[str, Any], proprio_norm: Any = None) -> dict[str, Array]:
    """Flax variables ``{"params": ...}`` of a student -> flat ``"student/..."`` float32 arrays.

    ``proprio_norm`` (anything with ``mean`` and ``std`` (P,), e.g. the running statistics
    ``StudentState.proprio_norm``) adds ``"student/proprio_norm/mean"`` and ``".../std"``;
    None leaves them out (identity normalisation).
    """
    tree = {PREFIX: variables["params"]}
    if proprio_norm is not None:
        tree[PREFIX] = {**tree[PREFIX], NORM: {"mean": np.asarray(proprio_norm.mean),
                                               "std": np.asarray(proprio_norm.std)}}
    return flatten_params(tree)


def _num_hidden(tree: Mapping[str, Any]) -> int:
    return sum(1 for k in tree if k.startswith("hidden_"))


def _affine(p: tuple[Array, Array], x: Array) -> Array:
    """Dense layer ``x (..., D) @ kernel (D, E) + bias (E,)``."""
    return x @ p[0] + p[1]


def _check(name: str, got: tuple[int, ...], want: tuple[int, ...]) -> None:
    if tuple(got) != tuple(want):
        raise ValueError(f"student parameter {name} has shape {tuple(got)}, the config says "
                         f"{tuple(want)}")


@dataclasses.dataclass(frozen=True, eq=False)
class NumpyStudent:
    """Student inference, ``act(latent (B, L), proprio (B, P), noise (B, A)) -> (B, A)``.

    Build it with ``build_student``; the fields are the precomputed, float32 C-contiguous
    arrays.

    Attributes:
      arch: the architecture.
      proprio_mean, proprio_std: (P,) proprio statistics; the student sees
        ``(proprio − mean) / std`` (None: raw proprio, the identity).
      latent_mlp: ``LatentMLP`` parameters (nested dict).
      head: MLP student only, the action MLP's parameters.
      in_proj, cond_proj, out: (kernel, bias) of ``in_proj`` (A, W), ``cond_proj`` (C, W),
        ``final/out`` (W, A).
      blocks: per block ((kernel, bias) of fc_0, (kernel, bias) of fc_1), each (W, W), (W,).
      t_embed: (k, 1, W) ``TimestepEmbed`` of the k DDIM timesteps.
      adaln: (kernel, bias) of every block's ``adaln`` ((W, 3W): shift, scale, gate) and the
        final layer's ((W, 2W): shift, scale), each scale's bias + 1.
      style: per block (kernel (S, W), bias (W,)) of ``style_i`` (empty: no style input).
      coef: (k−1, 2) DDIM step coefficients (``ddim_coefficients``).
      timesteps: (k,) DDIM timesteps.
    """

    arch: StudentArch
    latent_mlp: dict[str, Any]
    proprio_mean: Array | None = None
    proprio_std: Array | None = None
    head: dict[str, Any] | None = None
    in_proj: tuple[Array, Array] | None = None
    cond_proj: tuple[Array, Array] | None = None
    out: tuple[Array, Array] | None = None
    blocks: tuple[tuple[tuple[Array, Array], tuple[Array, Array]], ...] = ()
    t_embed: Array | None = None
    adaln: tuple[tuple[Array, Array], ...] = ()
    style: tuple[tuple[Array, Array], ...] = ()
    coef: tuple[tuple[np.float32, np.float32], ...] = ()
    timesteps: Array | None = None

    def condition(self, latent: Array, proprio: Array) -> Array:
        """cond (B, C) = concat(LatentMLP(latent (B, L)), normalised raw proprio (B, P))."""
        p = self.latent_mlp
        latent = np.asarray(latent, np.float32)
        if not self.arch.content:
            latent = np.zeros_like(latent)
        embed = mlp(p, latent, _num_hidden(p), _ELU, False)
        proprio = np.asarray(proprio, np.float32)
        if self.proprio_mean is not None:
            proprio = (proprio - self.proprio_mean) / self.proprio_std
        return np.concatenate([embed, proprio], axis=-1)

    def act(self, latent: Array, proprio: Array, noise: Array | None = None,
            style: Array | None = None, alpha: float | None = None) -> Array:
        """Action (B, A) from latent (B, L), raw proprio (B, P) and initial noise x_T (B, A).

        The diffusion student runs k DDIM steps (η = 0) from ``noise``; the MLP student
        ignores it. A styled student (``arch.style_dim`` > 0) also needs ``style`` (B, S);
        ``alpha`` overrides ``arch.style_strength``.
        """
        cond = self.condition(latent, proprio)
        if self.head is not None:
            return mlp(self.head, cond, _num_hidden(self.head), _ELU, False)
        if noise is None:
            raise ValueError("the diffusion student needs the initial noise x_T (B, A)")
        k, b, w = self.t_embed.shape[0], cond.shape[0], self.arch.width
        y = self.t_embed + _affine(self.cond_proj, cond)  # (k, B, W)
        if self.style:
            mods = self._styled_mods(y, style, alpha)
        else:
            y = _SILU(y).reshape(k * b, w)
            mods = [_affine(p, y).reshape(k, b, -1) for p in self.adaln]  # (k, B, 3W | 2W)
        x = np.asarray(noise, np.float32)
        for i, (c_x, c_0) in enumerate(self.coef):
            x = c_x * x + c_0 * self.denoise(x, [m[i] for m in mods])
        return self.denoise(x, [m[-1] for m in mods])

    def _styled_mods(self, y: Array, style: Array | None, alpha: float | None) -> list[Array]:
        """Per-step modulations (k, B, 3W | 2W) of a styled student: block i from
        ``SiLU(y + α·style_i(style))``, the final layer from ``SiLU(y)``."""
        s = self.arch.style_dim
        if style is None:
            raise ValueError(f"this student has a style input: give style (B, {s})")
        style = np.asarray(style, np.float32)
        if style.ndim != 2 or style.shape != (y.shape[1], s):
            raise ValueError(f"style of shape {style.shape}: expected ({y.shape[1]}, {s})")
        a = np.float32(self.arch.style_strength if alpha is None else alpha)
        k, b, w = y.shape
        mods = []
        for p, st in zip(self.adaln[:-1], self.style, strict=True):
            y_i = _SILU(y + a * _affine(st, style)).reshape(k * b, w)
            mods.append(_affine(p, y_i).reshape(k, b, -1))
        mods.append(_affine(self.adaln[-1], _SILU(y).reshape(k * b, w)).reshape(k, b, -1))
        return mods

    def denoise(self, x_t: Array, mods: list[Array]) -> Array:
        """x0_hat (B, A) of x_t (B, A) given one step's modulations: per block (B, 3W) =
        (shift, 1 + scale, gate), then the final layer's (B, 2W) = (shift, 1 + scale)."""
        w = self.arch.width
        h = _affine(self.in_proj, x_t)
        for (fc_0, fc_1), m in zip(self.blocks, mods, strict=False):
            z = _layer_norm(h, {"scale": m[:, w:2 * w], "bias": m[:, :w]})
            h = h + m[:, 2 * w:] * _affine(fc_1, _SILU(_affine(fc_0, z)))
        m = mods[-1]
        return _affine(self.out, _layer_norm(h, {"scale": m[:, w:], "bias": m[:, :w]}))

    __call__ = act


def _f32(x: Array) -> Array:
    return np.ascontiguousarray(x, dtype=np.float32)


def _pair(p: Mapping[str, Array]) -> tuple[Array, Array]:
    return _f32(p["kernel"]), _f32(p["bias"])


def build_student(arch: StudentArch, params: Mapping[str, Array]) -> NumpyStudent:
    """The NumPy student of ``arch`` from flat ``"student/..."`` parameters (``student_params``).

    Raises:
      ValueError: the parameters do not form a student of ``arch`` (missing layers, other
        sizes, a style-injecting denoiser, an unknown kind).
    """
    if arch.kind not in ("diffusion", "mlp"):
        raise ValueError(f"unknown student kind {arch.kind!r}")
    if arch.kind == "mlp" and (arch.style_dim or not arch.content):
        raise ValueError("the MLP student has no style input (style_dim 0, content on)")
    tree = unflatten({k: _f32(v) for k, v in params.items()}, PREFIX)
    body = "mlp" if arch.kind == "mlp" else "denoiser"
    if "latent_mlp" not in tree or body not in tree:
        raise ValueError(f"no '{PREFIX}/latent_mlp/...' and '{PREFIX}/{body}/...' parameters: "
                         f"not a {arch.kind} student")
    try:
        common = dict(arch=arch, latent_mlp=tree["latent_mlp"]["mlp"], **_stats(tree.get(NORM)))
        if arch.kind == "mlp":
            _check("mlp/out/kernel", tree["mlp"]["out"]["kernel"].shape[-1:], (arch.action_dim,))
            return NumpyStudent(**common, head=tree["mlp"])
        return NumpyStudent(**common, **_denoiser_fields(arch, tree["denoiser"]))
    except KeyError as err:
        raise ValueError(f"the student parameters lack {err}") from err


def _stats(norm: Mapping[str, Array] | None) -> dict[str, Array]:
    """``NumpyStudent``'s ``proprio_mean`` / ``proprio_std`` of ``{"mean", "std"}`` (None: none)."""
    if norm is None:
        return {}
    mean, std = norm["mean"], norm["std"]
    if mean.ndim != 1 or mean.shape != std.shape:
        raise ValueError(f"proprio statistics of shapes {mean.shape} (mean) and {std.shape} "
                         "(std): expected two (P,)")
    return dict(proprio_mean=mean, proprio_std=std)


def _denoiser_fields(arch: StudentArch, d: Mapping[str, Any]) -> dict[str, Any]:
    """``NumpyStudent`` fields of the denoiser parameter tree ``d`` (checked against ``arch``)."""
    a, w = arch.action_dim, arch.width
    names = [f"block_{j}" for j in range(arch.depth)]
    styles = sorted(k for k in d if k.startswith("style_"))
    if arch.style_dim == 0 and styles:
        raise ValueError(f"the denoiser has style layers {styles}, the config says style_dim 0")
    if arch.style_dim > 0:
        if styles != sorted(f"style_{j}" for j in range(arch.depth)):
            raise ValueError(f"the denoiser has style layers {styles}, a styled student of "
                             f"depth {arch.depth} needs one per block")
        for j in range(arch.depth):
            _check(f"denoiser/style_{j}/kernel", d[f"style_{j}"]["kernel"].shape,
                   (arch.style_dim, w))
    found = sorted(k for k in d if k.startswith("block_"))
    if found != sorted(names):
        raise ValueError(f"the denoiser has blocks {found}, the config says depth {arch.depth}")
    _check("denoiser/in_proj/kernel", d["in_proj"]["kernel"].shape, (a, w))
    _check("denoiser/final/out/kernel", d["final"]["out"]["kernel"].shape, (w, a))
    _check("denoiser/t_embed/fc_0/kernel", d["t_embed"]["fc_0"]["kernel"].shape,
           (arch.freq_dim, w))
    adaln = [d[n]["adaln"] for n in names] + [d["final"]["adaln"]]
    for n, p in zip([*names, "final"], adaln, strict=True):
        _check(f"denoiser/{n}/adaln/kernel", p["kernel"].shape, (w, (2 if n == "final" else 3) * w))
    one_plus = np.zeros(3 * w, np.float32)
    one_plus[w:2 * w] = 1.0  # (shift, scale, gate): the scale columns get the 1 of 1 + scale
    timesteps = ddim_timesteps(arch.diffusion_steps, arch.ddim_steps)
    te = d["t_embed"]
    t_embed = _affine(_pair(te["fc_1"]), _SILU(_affine(_pair(te["fc_0"]), timestep_embedding(
        timesteps, arch.freq_dim))))
    coef = ddim_coefficients(cosine_alphas_cumprod(arch.diffusion_steps), timesteps)
    return dict(
        in_proj=_pair(d["in_proj"]), cond_proj=_pair(d["cond_proj"]),
        out=_pair(d["final"]["out"]),
        blocks=tuple((_pair(d[n]["fc_0"]), _pair(d[n]["fc_1"])) for n in names),
        t_embed=_f32(t_embed[:, None, :]),
        adaln=tuple((_f32(p["kernel"]), _f32(p["bias"] + one_plus[:p["bias"].shape[0]]))
                    for p in adaln),
        coef=tuple((c[0], c[1]) for c in coef), timesteps=timesteps,
        style=tuple(_pair(d[f"style_{j}"]) for j in range(arch.depth)) if arch.style_dim else (),
    )


__all__ = ["NORM", "PREFIX", "NumpyStudent", "StudentArch", "build_student",
           "cosine_alphas_cumprod", "ddim_coefficients", "ddim_timesteps", "student_params",
           "timestep_embedding"]

"""ObsSpec: the one named observation layout shared by the env, export and playback."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class ObsTerm:
    """One named block of an observation vector: ``size`` floats."""

    name: str
    size: int


@dataclasses.dataclass(frozen=True)
class ObsSpec:
    """An ordered list of named terms; the observation is their concatenation.

    ``history`` is the number of stacked frames of the terms named in ``history_terms`` (those
    terms' sizes already include it), kept here so export can say how the vector was made.
    """

    terms: tuple[ObsTerm, ...]
    history: int = 1
    history_terms: tuple[str, ...] = ()

    @property
    def size(self) -> int:
        return sum(t.size for t in self.terms)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.terms)

    def slices(self) -> dict[str, slice]:
        """name -> slice into the flat observation."""
        out, start = {}, 0
        for term in self.terms:
            out[term.name] = slice(start, start + term.size)
            start += term.size
        return out

    def concat(self, parts: Mapping[str, jax.Array]) -> jax.Array:
        """Concatenate ``parts`` (name -> (..., size)) in spec order, checking every size."""
        missing = [t.name for t in self.terms if t.name not in parts]
        if missing:
            raise KeyError(f"observation terms missing: {missing}")
        blocks = []
        for term in self.terms:
            block = parts[term.name]
            if block.shape[-1] != term.size:
                raise ValueError(f"term '{term.name}': size {block.shape[-1]}, spec {term.size}")
            blocks.append(block)
        return jnp.concatenate(blocks, axis=-1)

    def split(self, obs: jax.Array) -> dict[str, jax.Array]:
        """Inverse of ``concat``: name -> (..., size) views of a flat observation."""
        return {name: obs[..., s] for name, s in self.slices().items()}

    def to_dict(self) -> dict:
        return {
            "terms": [[t.name, t.size] for t in self.terms],
            "history": self.history,
            "history_terms": list(self.history_terms),
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> ObsSpec:
        return cls(
            terms=tuple(ObsTerm(str(n), int(s)) for n, s in d["terms"]),
            history=int(d.get("history", 1)),
            history_terms=tuple(d.get("history_terms", ())),
        )

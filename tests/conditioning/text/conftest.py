"""``text_encoder``: the real all-MiniLM-L6-v2 encoder, loaded once per module; tests that use
it skip when the packages or the weights wheel are not installed."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def text_encoder():
    from ghost_jax.conditioning.text import MissingTextDependency, load_text_encoder

    try:
        return load_text_encoder()
    except MissingTextDependency as err:
        pytest.skip(f"text encoder unavailable: {err}")

"""Pick numpy or jax.numpy from the arguments, so one implementation serves both.

`bvh` must stay light to import: jax is only imported when a jax array is passed in.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np


def is_jax(x: Any) -> bool:
    """True when ``x`` is a jax array or tracer (checked without importing jax)."""
    return type(x).__module__.startswith(("jax", "jaxlib"))


def namespace(*arrays: Any) -> ModuleType:
    """``jax.numpy`` if any argument is a jax array or tracer, else ``numpy``."""
    if any(is_jax(a) for a in arrays):
        import jax.numpy as jnp

        return jnp
    return np

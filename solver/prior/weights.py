"""The lifter's weights file: the network's arrays and what made them, in one ``.npz``.

Layout: ``meta`` (a JSON string: ``format``, the `NetworkConfig`, the training record of the model card) and one
array per parameter, ``p000``, ``p001``, ... in the order of the network's leaves, each with its tree path recorded
in ``meta["leaves"]`` so that a file of another network is refused rather than loaded wrong. Written through a
temporary file renamed onto the name, so an interrupted training never leaves half a file.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import asdict
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import SolverError

if TYPE_CHECKING:
    from .network import Lifter, NetworkConfig

FORMAT = "monocap-lifter-1"
DEFAULT = Path(__file__).resolve().parent / "lifter.npz"
RETRAIN = "python -m solver.prior.train"


def _leaves(model: Lifter) -> list[tuple[str, Any]]:
    import equinox as eqx
    import jax

    arrays = eqx.filter(model, eqx.is_array)
    flat, _ = jax.tree_util.tree_flatten_with_path(arrays)
    return [(jax.tree_util.keystr(path), leaf) for path, leaf in flat]


def save(model: Lifter, config: NetworkConfig, record: dict[str, Any], path: Path) -> None:
    """Write ``model`` (of ``config``) and its training ``record`` to ``path`` (``.npz``)."""
    leaves = _leaves(model)
    meta = {"format": FORMAT, "network": asdict(config), "leaves": [name for name, _ in leaves], "record": record}
    arrays = {f"p{i:03d}": np.asarray(leaf, dtype=np.float32) for i, (_, leaf) in enumerate(leaves)}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _broken(path: Path, why: str) -> SolverError:
    return SolverError(
        f"the learned prior's weights {path} {why}; reinstall monocap to restore the shipped file, or retrain it "
        f"with `{RETRAIN} --out {path}`"
    )


def load(path: Path = DEFAULT) -> tuple[Lifter, dict[str, Any]]:
    """The network and its meta data from ``path``; SolverError (one line, what to do) when the file is missing,
    corrupt or of another network."""
    import jax
    import jax.numpy as jnp

    from .network import Lifter, NetworkConfig

    if not path.is_file():
        raise _broken(path, "are missing")
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError, EOFError) as err:
        raise _broken(path, f"cannot be read ({type(err).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise _broken(path, f"are not a {FORMAT} file")
    try:
        config = NetworkConfig(**meta["network"])
        model = Lifter(config, jax.random.PRNGKey(0))
    except (TypeError, ValueError, KeyError):
        raise _broken(path, "describe a network this version cannot build") from None
    leaves = _leaves(model)
    names = [name for name, _ in leaves]
    if names != meta.get("leaves") or len(arrays) != len(leaves):
        raise _broken(path, "are of another network layout")
    values = []
    for i, (_, leaf) in enumerate(leaves):
        a = arrays.get(f"p{i:03d}")
        if a is None or a.shape != leaf.shape or not np.all(np.isfinite(a)):
            raise _broken(path, f"have a bad array for {names[i]}")
        values.append(jnp.asarray(a, dtype=jnp.float32))
    import equinox as eqx

    arrays_tree, static = eqx.partition(model, eqx.is_array)
    treedef = jax.tree_util.tree_structure(arrays_tree)
    return eqx.combine(jax.tree_util.tree_unflatten(treedef, values), static), meta


@lru_cache(maxsize=2)
def shipped(path: str = str(DEFAULT)) -> tuple[Lifter, dict[str, Any]]:
    """`load` of the shipped weights, once per process."""
    return load(Path(path))

"""Train the lifter from the shared motion capture: ``python -m solver.prior.train [--data ../shared/data] [--out F]``.

Training code only (needs the ``train`` extra: optax). Deterministic from ``--seed`` on one machine: the samples come
from one generator in a fixed order, the initial weights from `jax.random`.

Data (`solver.prior.data`): the CMU trials of the training subjects, each on its own proportions and on
``--variants`` random re-proportioned copies (`synthetic.proportions`: every segment within +-`PROPORTION_SPREAD`);
every batch is new samples (`solver.prior.samples`). The validation subject's trials, filmed by fixed random
cameras with the same noise (and again without it), are scored every ``--eval-every`` steps (MPJPE of the
root-relative prediction, mm, and the share of limb bones whose depth side, toward or away from the camera, is
right). The weights and what made them are written to ``--out`` (default: the shipped file,
`solver.prior.weights.DEFAULT`) through a temporary file, and the model card beside them.

Loss per keypoint: the Euclidean error of the position (the MPJPE the figures report), plus `NLL_WEIGHT` times the
Gaussian negative log-likelihood of that error under the predicted standard deviation (the error held fixed there,
so that the uncertainty learns the error without the positions trading accuracy for it).
"""

from __future__ import annotations

import argparse
import os
import platform
import queue
import sys
import threading
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from .data import TEST_SUBJECT, TRAIN_SUBJECTS, VALIDATION_SUBJECT, load_sequence, split_files
from .features import K
from .network import Lifter, NetworkConfig, split_output
from .samples import NoiseRanges, SampleConfig, Sampler

PROPORTION_SPREAD = 0.15
NLL_WEIGHT = 0.1
LIMB_BONES = (
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
)


def loss_fn(model: Lifter, x: Any, target: Any, ok: Any, key: Any) -> tuple[Any, Any]:
    """The batch's loss and its mean position error (body scales): ``x [B, frames, FEATURES]``, ``target [B, 17,
    3]``, ``ok [B, 17]``."""
    import jax
    import jax.numpy as jnp

    keys = jax.random.split(key, x.shape[0])
    out = jax.vmap(model)(x, keys)
    pos, log_sigma = split_output(out)
    err = jnp.sqrt(jnp.sum((pos - target) ** 2, axis=-1) + 1e-12)
    e2 = jax.lax.stop_gradient(err) ** 2
    log_sigma = jnp.clip(log_sigma, -7.0, 3.0)
    nll = 0.5 * e2 * jnp.exp(-2.0 * log_sigma) + 3.0 * log_sigma
    w = ok.astype(err.dtype)
    n = jnp.maximum(jnp.sum(w), 1.0)
    mpjpe = jnp.sum(err * w) / n
    return mpjpe + NLL_WEIGHT * jnp.sum(nll * w) / n, mpjpe


def predict(model: Lifter, x: np.ndarray, batch: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``[n, 17, 3]`` and log standard deviations ``[n, 17]`` for windows ``x [n, frames, FEATURES]``."""
    from .lift import apply

    outs = [np.asarray(apply(model, x[s : s + batch])) for s in range(0, x.shape[0], batch)]
    out = np.concatenate(outs)
    pos, log_sigma = split_output(out)
    return np.asarray(pos), np.asarray(log_sigma)


def depth_sides(pos: np.ndarray, target: np.ndarray) -> float:
    """The share of limb bones (`LIMB_BONES`) whose depth sign matches the target's, among bones with more than 5%
    of a body scale of depth (the others have no side to get wrong)."""
    from capture import COCO17

    idx = [(COCO17.index(a), COCO17.index(b)) for a, b in LIMB_BONES]
    right = total = 0
    for a, b in idx:
        dz_t = target[:, b, 2] - target[:, a, 2]
        dz_p = pos[:, b, 2] - pos[:, a, 2]
        clear = np.abs(dz_t) > 0.05
        right += int(np.sum(np.sign(dz_t[clear]) == np.sign(dz_p[clear])))
        total += int(np.sum(clear))
    return right / max(total, 1)


def evaluate(model: Lifter, val: tuple[np.ndarray, ...]) -> dict[str, float]:
    """MPJPE (mm) and depth-side share of ``model`` on fixed validation samples."""
    x, target, ok, scale = val
    pos, log_sigma = predict(model, x)
    err = np.linalg.norm(pos - target, axis=-1) * scale[:, None] * 1000.0
    return {
        "mpjpe_mm": float(np.sum(err * ok) / np.sum(ok)),
        "depth_sides": depth_sides(pos, target),
        "sigma_ratio": float(
            np.median(np.exp(log_sigma)[ok] * scale.repeat(K).reshape(-1, K)[ok] * 1000.0) / np.median(err[ok])
        ),
    }


def _prefetch(sampler: Sampler, rng: np.random.Generator, batch: int, steps: int) -> queue.Queue:
    """Batches made on a thread, in order (the generator is used by that thread alone)."""
    q: queue.Queue = queue.Queue(maxsize=4)

    def work() -> None:
        for _ in range(steps):
            q.put(sampler.sample(rng, batch))

    threading.Thread(target=work, daemon=True).start()
    return q


def validation_sets(
    data: Path, splits: dict[str, list[Path]], samples: SampleConfig, seed: int, count: int
) -> tuple[list[Any], tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """The validation subject's sequences and its fixed samples: ``count`` with the training's noise and a quarter as
    many clean ones, drawn from ``seed + 1`` (the same on every run)."""
    val_seqs = [load_sequence(p, data) for p in splits["validation"]]
    val = Sampler(val_seqs, samples).sample(np.random.default_rng(seed + 1), count)
    clean = Sampler(val_seqs, replace(samples, noise=NoiseRanges(clean=1.0)))
    return val_seqs, val, clean.sample(np.random.default_rng(seed + 1), count // 4)


def write_card(args: argparse.Namespace) -> dict[str, Any]:
    """Score the weights at ``args.out`` on the validation samples of their own training seed and write their model
    card beside them (for weights whose card is missing or out of date); returns the updated record."""
    from . import weights

    data = Path(args.data)
    model, meta = weights.load(Path(args.out))
    record = meta["record"]
    samples = SampleConfig(frames=record["samples"]["frames"])  # the training's ranges are the defaults
    _, val, val_clean = validation_sets(data, split_files(data), samples, record["training"]["seed"], args.val_samples)
    scores = {"step": record["training"]["steps"], **evaluate(model, val)}
    scores["clean_mpjpe_mm"] = evaluate(model, val_clean)["mpjpe_mm"]
    record["validation"] = scores
    card = _card_path(Path(args.out))
    card.write_text(model_card(record))
    print(f"wrote {card}: validation {scores['mpjpe_mm']:.1f} mm (clean {scores['clean_mpjpe_mm']:.1f})")
    return record


def _card_path(out: Path) -> Path:
    from . import weights

    return out.parent / "MODEL_CARD.md" if out.resolve() == weights.DEFAULT else out.with_suffix(".md")


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Train and write the weights; returns the model card's record."""
    import equinox as eqx
    import jax
    import optax

    from synthetic.proportions import random_proportions

    from . import weights

    data = Path(args.data)
    splits = split_files(data)
    if not splits["train"]:
        raise SystemExit(f"no training files under {data / 'mocap'}: pass --data (the shared data folder)")
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    train_seqs = []
    for path in splits["train"]:
        train_seqs.append(load_sequence(path, data))
        for _ in range(args.variants):
            train_seqs.append(load_sequence(path, data, random_proportions(rng, PROPORTION_SPREAD)))
    net = NetworkConfig(levels=args.levels, channels=args.channels, dropout=args.dropout)
    samples = SampleConfig(frames=net.frames)
    sampler = Sampler(train_seqs, samples)
    val_seqs, val, val_clean = validation_sets(data, splits, samples, args.seed, args.val_samples)
    frames = int(sum(s.points.shape[0] for s in train_seqs[:: args.variants + 1]))
    print(
        f"data: {len(splits['train'])} training files ({frames} frames, {args.variants} proportion variants each), "
        f"{len(val_seqs)} validation files; {time.perf_counter() - t0:.1f} s",
        flush=True,
    )

    model = Lifter(net, jax.random.PRNGKey(args.seed))
    schedule = optax.warmup_cosine_decay_schedule(0.0, args.lr, min(1000, args.steps // 10), args.steps, args.lr * 0.01)
    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adamw(schedule, weight_decay=1e-4))
    state = opt.init(eqx.filter(model, eqx.is_array))

    @eqx.filter_jit
    def step(model: Lifter, state: Any, x: Any, target: Any, ok: Any, key: Any) -> tuple[Any, Any, Any]:
        (_, mpjpe), grads = eqx.filter_value_and_grad(loss_fn, has_aux=True)(model, x, target, ok, key)
        updates, state = opt.update(grads, state, eqx.filter(model, eqx.is_array))
        return eqx.apply_updates(model, updates), state, mpjpe

    batches = _prefetch(sampler, rng, args.batch, args.steps)
    key = jax.random.PRNGKey(args.seed + 2)
    history = []
    t1 = time.perf_counter()
    running = 0.0
    for i in range(1, args.steps + 1):
        x, target, ok, _ = batches.get()
        key, sub = jax.random.split(key)
        model, state, mpjpe = step(model, state, x, target, ok, sub)
        running += float(mpjpe)
        if i % args.eval_every == 0 or i == args.steps:
            scores = evaluate(model, val)
            scores["clean_mpjpe_mm"] = evaluate(model, val_clean)["mpjpe_mm"]
            rate = i / (time.perf_counter() - t1)
            eta = (args.steps - i) / rate
            history.append({"step": i, "train_body_scales": running / args.eval_every, **scores})
            print(
                f"step {i}/{args.steps}  train {running / args.eval_every * 1400:.1f} mm  "
                f"val {scores['mpjpe_mm']:.1f} mm (clean {scores['clean_mpjpe_mm']:.1f})  "
                f"depth sides {scores['depth_sides']:.3f}  "
                f"sigma/err {scores['sigma_ratio']:.2f}  {rate:.1f} steps/s  ETA {eta / 60:.1f} min",
                flush=True,
            )
            running = 0.0
    seconds = time.perf_counter() - t0
    import equinox
    import jax as jax_

    record = {
        "network": asdict(net),
        "samples": asdict(samples),
        "training": {
            "seed": args.seed,
            "steps": args.steps,
            "batch": args.batch,
            "learning_rate": args.lr,
            "proportion_variants": args.variants,
            "proportion_spread": PROPORTION_SPREAD,
            "nll_weight": NLL_WEIGHT,
            "seconds": round(seconds, 1),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "versions": {
                "jax": jax_.__version__,
                "equinox": equinox.__version__,
                "optax": optax.__version__,
                "numpy": np.__version__,
            },
            "date": time.strftime("%Y-%m-%d"),
        },
        "data": {
            "train": [p.relative_to(data).as_posix() for p in splits["train"]],
            "train_subjects": list(TRAIN_SUBJECTS),
            "validation": [p.relative_to(data).as_posix() for p in splits["validation"]],
            "validation_subject": VALIDATION_SUBJECT,
            "held_out": [p.relative_to(data).as_posix() for p in splits["test"]],
            "test_subject": TEST_SUBJECT,
        },
        "validation": history[-1] if history else {},
        "history": history,
    }
    out = Path(args.out)
    weights.save(model, net, record, out)
    card = _card_path(out)
    card.write_text(model_card(record))
    print(f"wrote {out} and {card} ({seconds / 60:.1f} min)")
    return record


def model_card(record: dict[str, Any]) -> str:
    """The model card (Markdown) of a training ``record``: what the weights are, from which data, how trained, what
    they reached on the validation subject."""
    net, tr, data, val = record["network"], record["training"], record["data"], record.get("validation", {})
    lines = [
        "# The learned prior's lifter: model card",
        "",
        "Written by `python -m solver.prior.train` with the weights beside it (`lifter.npz`); do not edit by hand.",
        "",
        "## What it is",
        f"A temporal convolution (VideoPose3D's design, {net['levels']} levels of kernel 3, {net['channels']} "
        f"channels, a window of {3 ** net['levels']} frames) from camera-normalised COCO-17 keypoints to the "
        "middle frame's root-relative 3D keypoints in the camera frame, with a standard deviation per keypoint "
        "(`solver/prior/features.py` defines input and output). Licence: the project's (MIT); trained only on the "
        "CMU Graphics Lab Motion Capture Database, free for research and commercial use (mocap.cs.cmu.edu; the "
        "database was created with funding from NSF EIA-0196217).",
        "",
        "## Data",
        f"- Training: CMU subjects {', '.join(data['train_subjects'])} ({len(data['train'])} trials of "
        "`data/mocap/cmu_iclone`), each on its own proportions and on "
        f"{tr['proportion_variants']} copies with every limb segment rescaled within "
        f"+-{100 * tr['proportion_spread']:.0f}%; random virtual cameras, speeds, mirroring and detector-like "
        "noise (`solver/prior/samples.py`).",
        f"- Validation (settings were chosen on it): CMU subject {data['validation_subject']} "
        f"({len(data['validation'])} trials).",
        f"- Held out (never trained on, never used to choose anything): CMU subject {data['test_subject']} and "
        f"the {len(data['held_out']) - sum(p.startswith('mocap/') for p in data['held_out'])} files of `data/bvh` "
        "(other tools and people; CMU subject 1's trial there excluded).",
        "",
        "## Training",
        f"- {tr['steps']} steps of batch {tr['batch']}, AdamW, learning rate {tr['learning_rate']} "
        f"(warm-up, cosine decay), seed {tr['seed']}: {tr['seconds'] / 60:.0f} minutes on {tr['machine']} "
        f"({tr['date']}).",
        "- Versions: " + ", ".join(f"{k} {v}" for k, v in tr["versions"].items()) + ".",
        f"- Retrain: `python -m solver.prior.train --steps {tr['steps']} --seed {tr['seed']}` from the project root "
        "with `../shared/data` present (`pip install -e '.[train]'`); the same seed gives the same samples and "
        "initial weights.",
        "",
        "## What it reached (validation subject, the training noise)",
    ]
    if val:
        lines += [
            f"- MPJPE of the root-relative 3D: {val['mpjpe_mm']:.1f} mm with the training's noise, "
            f"{val['clean_mpjpe_mm']:.1f} mm on clean keypoints.",
            f"- Limb bones on the right depth side (toward or away from the camera, where the bone has more than "
            f"5% of a body scale of depth): {100 * val['depth_sides']:.1f}%.",
            f"- Predicted standard deviation over actual error (median): {val['sigma_ratio']:.2f}.",
        ]
    lines += [
        "",
        "Figures of the whole solver with the prior are in `docs/accuracy.md` (`benchmarks/accuracy/heldout.py`,",
        "`benchmarks/accuracy/real_clip.py`).",
        "",
    ]
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    from .weights import DEFAULT

    p = argparse.ArgumentParser(prog="python -m solver.prior.train", description=__doc__.splitlines()[0])
    p.add_argument("--data", default=str(Path(__file__).resolve().parents[2].parent / "shared" / "data"))
    p.add_argument("--out", default=str(DEFAULT))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=10000)
    p.add_argument("--batch", type=int, default=512)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--levels", type=int, default=3)
    p.add_argument("--channels", type=int, default=256)
    p.add_argument("--dropout", type=float, default=0.1)
    p.add_argument("--variants", type=int, default=3)
    p.add_argument("--eval-every", type=int, default=500)
    p.add_argument("--val-samples", type=int, default=8192)
    p.add_argument(
        "--card-only",
        action="store_true",
        help="no training: score the weights at --out on the validation samples and write their card",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    (write_card if args.card_only else train)(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())

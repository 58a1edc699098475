"""Orbax checkpoints of a batched PPO runner state, plus the metrics gathered so far.

Layout inside a run folder:
    checkpoints/<updates done>/state/    orbax StandardCheckpointer of the runner-state leaves
    checkpoints/<updates done>/metrics.npz   per-update metrics of every run, updates [0, done)
    checkpoints/<updates done>/timings.json  compile, training and wall seconds spent so far,
                                             summed over the commands that made it (resumes)
The pytree structure is rebuilt from the run's config (same code, same config), so only leaves
are stored: restoring needs no pickled Python objects.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp


def _leaves_dict(tree) -> dict:
    # orbax refuses zero-size arrays (e.g. the empty state of an unused tree): those are rebuilt
    # from the abstract state on restore
    # jax.Arrays stay as they are: orbax writes sharded (also multi-host) arrays shard by shard
    leaves = jax.tree_util.tree_leaves(tree)
    return {f"leaf_{i:04d}": x if isinstance(x, jax.Array) else np.asarray(x)
            for i, x in enumerate(leaves) if np.size(x) > 0}


def save(run_dir: Path, updates_done: int, runner_state, metrics: dict[str, np.ndarray],
         timings: dict | None = None) -> Path:
    step_dir = Path(run_dir).absolute() / "checkpoints" / f"{updates_done:08d}"
    step_dir.mkdir(parents=True, exist_ok=True)
    ckpt = ocp.StandardCheckpointer()
    ckpt.save(step_dir / "state", _leaves_dict(runner_state), force=True)
    ckpt.wait_until_finished()
    if jax.process_index() == 0:
        if timings is not None:  # before metrics.npz: a checkpoint counts as written once that exists
            (step_dir / "timings.json").write_text(json.dumps(timings))
        np.savez(step_dir / "metrics.npz", **metrics)
    return step_dir


def saved_timings(step_dir: Path) -> dict | None:
    """The timings.json of a checkpoint; None for checkpoints written before it existed."""
    f = Path(step_dir) / "timings.json"
    return json.loads(f.read_text()) if f.exists() else None


def latest(run_dir: Path) -> tuple[int, Path] | None:
    root = Path(run_dir) / "checkpoints"
    done = sorted(int(p.name) for p in root.glob("[0-9]*") if (p / "metrics.npz").exists() and (p / "state").exists())
    return (done[-1], root / f"{done[-1]:08d}") if done else None


def restore(step_dir: Path, abstract_state) -> tuple[object, dict[str, np.ndarray]]:
    """abstract_state: a pytree with the structure, shapes and dtypes of the saved state."""
    leaves, treedef = jax.tree_util.tree_flatten(abstract_state)
    target = {f"leaf_{i:04d}": np.zeros(x.shape, x.dtype) for i, x in enumerate(leaves) if np.prod(x.shape) > 0}
    ckpt = ocp.StandardCheckpointer()
    got = ckpt.restore(Path(step_dir).absolute() / "state", target)
    restored = jax.tree_util.tree_unflatten(treedef, [
        np.asarray(got[f"leaf_{i:04d}"]) if np.prod(x.shape) > 0 else np.zeros(x.shape, x.dtype)
        for i, x in enumerate(leaves)])
    with np.load(Path(step_dir) / "metrics.npz") as f:
        metrics = {k: f[k] for k in f.files}
    return restored, metrics

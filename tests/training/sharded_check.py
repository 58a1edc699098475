"""Run in a subprocess with XLA_FLAGS=--xla_force_host_platform_device_count=4 (tests/training/
test_sharding.py): trains the same global batch unsharded and on meshes of 4 CPU devices, and
prints a JSON comparison. Not collected by pytest (no test_ prefix)."""

from __future__ import annotations

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from mrbt_jax import ppo
from mrbt_jax import sharding as shd
from mrbt_jax.autoreset import AutoReset
from mrbt_jax.spec import spec_from_dict
from mrbt_jax.wrappers import MRBTWrapper
from tests.training.toy_envs import KeyCorridor, corridor_spec

UPDATES = 3


def trainer_level(layouts) -> dict:
    env = AutoReset(MRBTWrapper(KeyCorridor(), spec_from_dict(corridor_spec(7)), "mrbt"))
    cfg = ppo.make_config("fast", num_envs=8, num_steps=32, minibatch_size=64, update_epochs=2, window=256,
                          total_steps=UPDATES * 256)
    keys = jnp.stack([jax.random.key(s) for s in range(4)])

    # one init per run, stacked: the reference the sharded runs must reproduce
    init = jax.jit(ppo.make_trainer(cfg, env).init)
    rs0 = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[init(k) for k in keys])

    def train(mesh):
        trainer = ppo.make_trainer(cfg, env, mesh)
        run = lambda rs: trainer.run(rs, None, UPDATES)  # noqa: E731
        if mesh is None:
            return jax.jit(jax.vmap(run))(rs0), None
        rs = jax.device_put(rs0, shd.runner_state_shardings(rs0, mesh))
        out = jax.jit(jax.vmap(run, spmd_axis_name=shd.RUNS))(rs)
        leaf = jax.tree_util.tree_leaves(out[0].env_state)[0]
        return out, {"spec": str(leaf.sharding.spec), "devices": len(leaf.sharding.device_set),
                     "shard_shape": list(leaf.addressable_shards[0].data.shape), "shape": list(leaf.shape)}

    (ref_rs, ref_m), _ = train(None)
    out = {}
    for layout in layouts:
        mesh = shd.make_mesh(4, layout, num_runs=4, num_envs=8)
        (rs, m), placed = train(mesh)
        diff = jax.tree_util.tree_map(lambda a, b: float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b)))),
                                      rs.params, ref_rs.params)
        out[layout] = {
            "placed": placed,
            "params_max_abs_diff": max(jax.tree_util.tree_leaves(diff)),
            "episodes_equal": bool(np.array_equal(m["episodes"], ref_m["episodes"])),
            "successes_equal": bool(np.array_equal(m["successes"], ref_m["successes"])),
            "v_loss_max_rel_diff": float(np.max(np.abs(m["v_loss"] - ref_m["v_loss"])
                                                / (np.abs(ref_m["v_loss"]) + 1e-6))),
        }
    out["params_scale"] = max(float(np.max(np.abs(x))) for x in jax.tree_util.tree_leaves(ref_rs.params))
    out["trained_episodes"] = int(np.sum(ref_m["episodes"]))
    return out


def cli_level(tmp: str) -> dict:
    from experiments.run import main

    spec = f"{tmp}/spec.yaml"
    with open(spec, "w") as f:
        yaml.safe_dump(corridor_spec(7), f)
    common = ["env=tests.training.toy_envs:KeyCorridor", "progress=false", "eval_episodes=16", f"spec={spec}",
              "ablation=all", "seeds=2", "total_steps=4096", "checkpoints=2", f"out={tmp}",
              "ppo.num_envs=8", "ppo.minibatch_size=256", "ppo.num_steps=256"]
    one = main(common + ["name=one"])
    four = main(common + ["name=four", "devices=4", "mesh=runs=2,data=2"])
    resumed = None
    import shutil

    part = f"{tmp}/part"
    shutil.copytree(four, part)
    shutil.rmtree(f"{part}/checkpoints/00000001")
    resumed = main([f"resume={part}", "progress=false", "devices=4", "mesh=data"])

    def rows(run):
        import csv

        with open(f"{run}/metrics.csv") as f:
            return list(csv.DictReader(f))

    a, b, c = rows(one), rows(four), rows(resumed)
    exact = ("ablation", "seed", "window", "episodes", "successes")
    summary = json.load(open(f"{four}/summary.json"))
    return {"rows": len(a), "exact_columns_equal": all(all(x[k] == y[k] for k in exact) for x, y in zip(a, b)),
            "resumed_exact_columns_equal": all(all(x[k] == y[k] for k in exact) for x, y in zip(a, c)),
            "pg_loss_max_abs_diff": max(abs(float(x["pg_loss"]) - float(y["pg_loss"])) for x, y in zip(a, b)),
            "placement": summary["placement"]}


def bench_level(tmp: str) -> dict:
    from experiments.bench.scaling import main

    spec = f"{tmp}/spec.yaml"
    with open(spec, "w") as f:
        yaml.safe_dump(corridor_spec(7), f)
    result = main(["config=lockedroom", "env=tests.training.toy_envs:KeyCorridor", f"spec={spec}",
                   "devices=1,2,4,8", "axes=runs,data", "updates=1", "seeds=2", f"out={tmp}/scaling"])
    return {"rows": [(r["axis"], r["devices"], r["runs"], r["num_envs"]) for r in result["rows"]],
            "skipped": result["skipped_devices"], "md": open(f"{tmp}/scaling/scaling.md").read()}


if __name__ == "__main__":
    # python -m tests.training.sharded_check trainer LAYOUT...  |  ... cli TMPDIR  |  ... bench TMPDIR
    mode, args = sys.argv[1], sys.argv[2:]
    result = trainer_level(args) if mode == "trainer" else {"cli": cli_level, "bench": bench_level}[mode](args[0])
    print("RESULT " + json.dumps({"devices": len(jax.devices()), mode: result}))

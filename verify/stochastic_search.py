"""Explicit-state search for MRBT mask traps under the MiniGrid dynamics, with or without key drops.

The Z3 model (verify/minigrid_model.py) has deterministic dynamics: with the key-drop rule (docs/reference.md
"MiniGrid") switched on, a mask that is safe there can still trap the agent. This module
enumerates every state reachable from one reset state when the agent takes only mask-allowed
actions and every step may or may not drop the carried object (the drop's draw is 0.0 or 0.99,
so both outcomes are explored), then asks of each reachable state whether some allowed path still
reaches success. A state from which none does is a *trap*: a policy that obeys the mask can never
finish from it, it can only time out.

With `dynamics=deterministic` there is no drop (one successor per action) and the search is the
universal form of the mask checks of verify.run, which are existential: from *every* state a
mask-obeying agent can reach from this reset state, the masks still let it reach the goal. That
catches what the existential checks miss, such as a go-to mask that works only from the reset
states where the key already lies next to the agent (docs/verification.md).

    python -m verify.stochastic_search env=doorkey [spec=experiments/specs/doorkey.yaml]
        [dynamics=stochastic|deterministic] [seeds=0,1] [ablation=mrbt] [max_states=400000]
        [out=results/verify/doorkey-<dynamics>-search.json]

The JAX env and the compiled tree are the step function (`step_with_draw` with the draw given
explicitly, `MRBTWrapper` for the mask), so this checks the very code training runs. States are
compared on grid, agent position and direction, carried object and the tree's state; the step
counter is left out (the horizon is set beyond reach, so truncation never ends a search path).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import BOX, DOOR, KEY
from mrbt_jax.cli import InputError, UsageError, key_values, parse_choice, parse_int, parse_int_list, parse_path, run

#: the drop's uniform draw: below any drop probability (drop when eligible) and above (no drop)
DRAWS = (0.0, 0.99)
#: states expanded per call, every call padded to it: one compile (most of a small search's time)
BATCH = 128


class _ExplicitDraw:
    """An env whose `step(key, ...)` takes the drop's U[0,1) draw in place of the PRNG key."""

    def __init__(self, env):
        self._env = env

    def __getattr__(self, name):
        return getattr(self._env, name)

    def step(self, draw, state, action, params=None):
        return self._env.step_with_draw(state, action, params, draw)


@dataclasses.dataclass
class SearchResult:
    seed: int
    reachable: int
    can_succeed: int
    traps: list[dict]  # descriptions of trapped states (at most `keep` of them)
    num_traps: int
    complete: bool  # False when max_states stopped the search
    seconds: float

    def to_dict(self):
        return dataclasses.asdict(self)


def _describe(env_state, tree_state, mask, action_names) -> dict:
    grid = np.asarray(env_state.grid)
    objects = [{"type": int(grid[y, x, 0]), "color": int(grid[y, x, 1]), "state": int(grid[y, x, 2]),
                "pos": [int(x), int(y)]} for y, x in zip(*np.nonzero(np.isin(grid[..., 0], (DOOR, KEY, BOX))))]
    return {"agent_pos": np.asarray(env_state.agent_pos).tolist(), "agent_dir": int(env_state.agent_dir),
            "carrying_type": int(np.asarray(env_state.carrying)[0]), "objects": objects,
            "tree_state": np.asarray(tree_state).tolist(),
            "allowed": [a for a, m in zip(action_names, np.asarray(mask)) if m]}


def check_searchable(env) -> None:
    """ValueError unless `env` is a MiniGrid env, deterministic, or stochastic with a drop
    probability that the two draws of DRAWS can express."""
    if not hasattr(env, "step_with_draw"):
        raise ValueError(f"{env!r} has no step_with_draw: the search needs a MiniGrid env (doorkey, lockedroom, "
                         "dronesupplier)")
    drop = float(env.default_params.drop_prob)
    if not getattr(env, "stochastic", False):
        if drop != 0.0:
            raise ValueError(f"{env!r} is deterministic but has drop probability {drop}")
        return
    if not 0.0 < drop < max(DRAWS):
        raise ValueError(f"drop probability {drop} must lie in (0, {max(DRAWS)}) for the two draws "
                         f"{DRAWS} to mean 'drop' and 'no drop'")


class TrapSearch:
    """The search of one (env, spec, ablation), compiled once and run from any reset seed."""

    def __init__(self, env, spec, ablation: str = "mrbt", max_states: int = 400_000, keep: int = 20,
                 batch: int = BATCH):
        from envs.minigrid.core import MiniGridParams
        from mrbt_jax.logic import compile_labeler, parse_formula
        from mrbt_jax.wrappers import MRBTWrapper

        check_searchable(env)
        self.env, self.max_states, self.keep, self.batch = env, max_states, keep, batch
        self.wrapper = wrapper = MRBTWrapper(_ExplicitDraw(env), spec, ablation)
        self.params = params = MiniGridParams(max_steps=jnp.int32(2**30), drop_prob=env.default_params.drop_prob)
        self.draw_values = DRAWS if env.stochastic else (max(DRAWS),)  # deterministic: no step drops
        draws = jnp.asarray(self.draw_values, jnp.float32)
        num_actions = env.num_actions

        def expand(states):
            def one(s):
                def by_action(a):
                    def by_draw(d):
                        obs, ns, _, term, _, info = wrapper.step(d, s, a, params)
                        return ns, term, info["success"], obs["action_mask"]
                    return jax.vmap(by_draw)(draws)
                return jax.vmap(by_action)(jnp.arange(num_actions))
            return jax.vmap(one)(states)

        self._expand = jax.jit(expand)
        self._reset = jax.jit(wrapper.reset)
        psi = compile_labeler([parse_formula(st.completion, env.task_space) for st in wrapper.spec.subtasks])
        self._psi = jax.jit(lambda es: psi(env.predicates(es), env.task(es)))

    def ticked(self, env_state) -> int | None:
        """The subtask the reactive tree ticks in `env_state` (the first whose psi is false)."""
        done = np.asarray(self._psi(env_state))
        return None if done.all() else int(np.argmin(done))

    def run(self, seed: int = 0, deadline: float | None = None) -> SearchResult:
        """Reachable states and traps from the reset state of `jax.random.key(seed)`; the search
        stops, incomplete, at `max_states` states or at time.perf_counter() = `deadline`."""
        env, params, batch = self.env, self.params, self.batch
        fan = env.num_actions * len(self.draw_values)

        def rows(states, n):
            """One bytes key per state: grid, agent, carried object, tree state."""
            es = states.env_state
            parts = [es.grid, es.agent_pos, es.agent_dir, es.carrying, states.reactive, states.memory]
            flat = [np.ascontiguousarray(np.asarray(p).reshape(n, -1)).view(np.uint8).reshape(n, -1) for p in parts]
            mat = np.concatenate(flat, axis=1)
            return [mat[i].tobytes() for i in range(n)]

        t0 = time.perf_counter()
        obs0, s0 = self._reset(jax.random.key(seed), params)
        s0 = jax.tree_util.tree_map(lambda x: np.asarray(x)[None], s0)
        ids = {rows(s0, 1)[0]: 0}
        store = [s0]            # chunks of states (numpy pytrees), in id order
        chunk_of = [(0, 0)]     # id -> (chunk, row)
        masks = [np.asarray(obs0["action_mask"])]
        succ_edges = defaultdict(set)
        wins = set()
        frontier = [0]
        complete = True

        def gather(idx):
            picked = [jax.tree_util.tree_map(lambda x, r=r: x[r], store[c]) for c, r in (chunk_of[i] for i in idx)]
            return jax.tree_util.tree_map(lambda *xs: np.stack(xs), *picked)

        while frontier and complete:
            new_frontier = []
            for j in range(0, len(frontier), batch):
                idx = frontier[j:j + batch]
                b = len(idx)
                padded = idx + [idx[0]] * (batch - b)  # one shape: `expand` compiles once
                ns, term, win, nmask = jax.tree_util.tree_map(lambda x: np.asarray(x)[:b],
                                                              self._expand(gather(padded)))
                allowed = np.stack([masks[i] for i in idx])[:, :, None]  # [b, A, 1]
                win = win & allowed
                for bi in np.nonzero(win.any(axis=(1, 2)))[0]:
                    wins.add(idx[bi])
                live = allowed & ~term  # successors that are still running
                flat = jax.tree_util.tree_map(lambda x: x.reshape((b * fan,) + x.shape[3:]), ns)
                keys = rows(flat, b * fan)
                live_flat = live.reshape(-1)
                mask_flat = nmask.reshape(b * fan, -1)
                new_rows = []
                for r in np.nonzero(live_flat)[0]:
                    k = keys[r]
                    sid = idx[r // fan]
                    nid = ids.get(k)
                    if nid is None:
                        nid = len(chunk_of)
                        ids[k] = nid
                        chunk_of.append((len(store), len(new_rows)))
                        new_rows.append(r)
                        masks.append(mask_flat[r])
                        new_frontier.append(nid)
                    succ_edges[sid].add(nid)
                if new_rows:
                    store.append(jax.tree_util.tree_map(lambda x, sel=np.asarray(new_rows): x[sel], flat))
                if len(chunk_of) > self.max_states or (deadline is not None and time.perf_counter() > deadline):
                    complete = False
                    break
            frontier = new_frontier

        # backward closure from the states with a winning allowed action
        preds = defaultdict(list)
        for u, vs in succ_edges.items():
            for v in vs:
                preds[v].append(u)
        good, stack = set(wins), list(wins)
        while stack:
            v = stack.pop()
            for u in preds[v]:
                if u not in good:
                    good.add(u)
                    stack.append(u)
        n = len(chunk_of)
        # with an incomplete search, unexpanded states cannot be judged: report traps only when complete
        trapped = [i for i in range(n) if i not in good] if complete else []
        names = list(env.task_space.actions)
        traps = []
        for i in trapped[:self.keep]:
            c, r = chunk_of[i]
            s = jax.tree_util.tree_map(lambda x: x[r], store[c])
            traps.append({**_describe(s.env_state, s.reactive if s.reactive.size else s.memory, masks[i], names),
                          "ticked": self.ticked(s.env_state)})
        return SearchResult(seed=seed, reachable=n, can_succeed=len(good), traps=traps, num_traps=len(trapped),
                            complete=complete, seconds=time.perf_counter() - t0)


def search(env, spec, seed: int = 0, ablation: str = "mrbt", max_states: int = 400_000, keep: int = 20,
           batch: int = BATCH) -> SearchResult:
    """Reachable states and traps of `env` under `spec`'s masks, from the reset state of
    `jax.random.key(seed)`: both outcomes of every drop when `env` is stochastic, no drop when not."""
    return TrapSearch(env, spec, ablation, max_states, keep, batch).run(seed)


KEYS = ("env", "spec", "dynamics", "seeds", "ablation", "max_states", "out")


def main(argv=None):
    import envs
    from mrbt_jax.spec import load_spec
    from mrbt_jax.spec_files import spec_for_task_space
    from mrbt_jax.wrappers import ABLATIONS

    args = key_values(sys.argv[1:] if argv is None else argv, KEYS)
    name = args.get("env", "doorkey")
    ablation = parse_choice("ablation", args.get("ablation", "mrbt"), ABLATIONS)
    dynamics = parse_choice("dynamics", args.get("dynamics", "stochastic"), ("stochastic", "deterministic"))
    seeds = parse_int_list("seeds", args.get("seeds", "0"))
    if not seeds:
        raise UsageError("seeds is empty; give the reset seeds to search from, e.g. seeds=0,1")
    if "spec" in args and not args["spec"].strip():
        raise UsageError("spec is empty; leave it out for the env's shipped spec")
    max_states = parse_int("max_states", args.get("max_states", "400000"), minimum=1)
    try:
        env = envs.make(name, stochastic=dynamics == "stochastic")
        check_searchable(env)
    except (KeyError, ValueError) as e:  # unknown env, or one the search cannot enumerate
        raise UsageError(f"env={name}: {e.args[0] if isinstance(e, KeyError) else e}") from None
    try:
        spec_path = args.get("spec") or spec_for_task_space(env.task_space.name)
        spec = load_spec(spec_path)
    except (ValueError, FileNotFoundError) as e:  # no spec for the env, or a bad spec file (SpecError)
        raise InputError(str(e)) from None
    out = Path(parse_path("out", args["out"]) if "out" in args else f"results/verify/{name}-{dynamics}-search.json")
    report = {"env": name, "spec": str(spec_path), "dynamics": dynamics,
              "ablation": ablation, "draws": DRAWS if dynamics == "stochastic" else (max(DRAWS),), "runs": []}
    searcher = TrapSearch(env, spec, ablation, max_states)
    for seed in seeds:
        res = searcher.run(seed)
        report["runs"].append(res.to_dict())
        partial = "" if res.complete else " (search stopped at max_states: incomplete)"
        print(f"seed {seed}: {res.reachable} reachable states, {res.num_traps} traps{partial} ({res.seconds:.0f} s)",
              flush=True)
        for t in res.traps[:3]:
            print("  trap:", json.dumps(t), flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    print(f"report: {out}")
    return 0 if all(r["num_traps"] == 0 and r["complete"] for r in report["runs"]) else 1


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))

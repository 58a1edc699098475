"""Baselines of the benchmark suite (experiments.bench).

- `python_mrbt`: the paper's-stack MRBT, a plain-Python tick of the template with formulas
  evaluated by `mrbt_jax.logic.evaluate` (our reference-interpreter idea; the authors' own stack
  also builds Z3 solvers per predicate per step and is slower still).
- `farama`: Farama minigrid stepped in Python, one env or gymnasium vector envs over processes,
  labelled from the Farama state in Python and rewarded by `python_mrbt`.
- `jax_peers`: XLand-MiniGrid and NAVIX under jit(vmap) + lax.scan, imported lazily.
- `placeholders`: stand-in modules for imports a library makes at import time but the benchmark
  never uses (pygame for minigrid's renderer; wandb, distrax, rlax, matplotlib for navix's agents
  and plotting), installed only when the real package is missing and reported in the results.
"""

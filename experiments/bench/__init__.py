"""Benchmarks and profiles of the project, and the baselines they time ours against.

    python -m experiments.bench [key=value ...]          # suite: ours vs the paper's stack and JAX peers
    python -m experiments.bench.env out=results/bench_env   # env step throughput, autoreset modes
    python -m experiments.bench.fetch engine=mjx|c          # Fetch on MJX or MuJoCo's C engine
    python -m experiments.bench.scaling config=lockedroom   # PPO on 1, 2, 4, 8 devices
    python -m experiments.bench.tick                        # the compiled MRBT tick alone
    python -m experiments.bench.profile_env out=results/profile   # where a step's time goes
    python -m experiments.bench.verify                      # verification time by horizon and grid size
    python -m experiments.bench.tree_compile                # MRBT compile time by number of subtasks

Modules: suite (the suite of `python -m experiments.bench`), env, fetch, scaling, tick,
profile_env, verify, tree_compile, outputs (the files a sweep writes), and baselines/ (Farama
minigrid with a Python MRBT, Z3 labels as the authors' code computes them, XLand-MiniGrid and
NAVIX rollouts). Every one writes JSON and Markdown into `out`.
"""

"""`python -m experiments.bench`: the benchmark suite (experiments/bench/suite.py)."""

from experiments.bench.suite import __doc__ as SUITE_DOC
from experiments.bench.suite import main
from mrbt_jax.cli import run

if __name__ == "__main__":
    raise SystemExit(run(main, doc=SUITE_DOC))

"""Whether a run repeats bit for bit, and the mode that makes GPU runs do so.

XLA:CPU runs every op in a fixed order: the same command gives the same metrics on the same
machine (tests/training/test_run_cli.py resumes bit-identically). XLA:GPU does not by default:
reductions and scatters may use atomics whose order varies from run to run, and autotuning picks
convolution and GEMM kernels by timing them, which can pick differently between runs. With
`reproducible=true` experiments.run sets XLA's `--xla_gpu_deterministic_ops=true` (deterministic
kernels; an op without one fails to compile rather than run nondeterministically) and
`--xla_gpu_autotune_level=0` (no timing-based choice) before JAX starts its backend. The run folder
records which case applies (config.yaml and summary.json, key `bit_identical`).
"""

from __future__ import annotations

import os

GPU_FLAGS = ("--xla_gpu_deterministic_ops=true", "--xla_gpu_autotune_level=0")


def backend_started() -> bool:
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()


def request(reproducible: bool) -> None:
    """Put the deterministic GPU flags into XLA_FLAGS; before JAX starts a backend, or it errs."""
    if not reproducible:
        return
    flags = os.environ.get("XLA_FLAGS", "").split()
    missing = [f for f in GPU_FLAGS if f not in flags]
    if not missing:
        return
    if backend_started():
        import jax

        if jax.default_backend() == "cpu":  # deterministic without the flags
            return
        raise RuntimeError("reproducible=true must be set before JAX starts its backend "
                           "(set XLA_FLAGS=" + " ".join(GPU_FLAGS) + " yourself in this process)")
    os.environ["XLA_FLAGS"] = " ".join(flags + missing)


def bit_identical(backend: str) -> str:
    """What the run folder says about repeating this run: by backend and the flags in force."""
    if backend == "cpu":
        return "yes: XLA:CPU is deterministic"
    flags = os.environ.get("XLA_FLAGS", "").split()
    if all(f in flags for f in GPU_FLAGS):
        return f"expected: {backend} with deterministic ops and no autotuning (reproducible=true)"
    return f"no: {backend} kernels may reduce in a different order each run (reproducible=true to ask for it)"

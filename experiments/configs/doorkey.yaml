# MiniGrid-DoorKey-16x16, 500 steps per episode (k=3 subtasks); deterministic dynamics.
# The paper's budget and seeds (docs/reference.md); spec: experiments/specs/doorkey.yaml.
env: doorkey
stochastic: false
total_steps: 1000000
ablation: mrbt
seeds: auto        # gpu_seeds on an accelerator, cpu_seeds on the CPU
gpu_seeds: 4
cpu_seeds: 1
preset: fast

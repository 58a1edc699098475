# MiniGrid-LockedRoom 19x19, 190 steps per episode (k=4 subtasks, 36 task variants); deterministic dynamics.
# The paper's budget and seeds (docs/reference.md); spec: experiments/specs/lockedroom.yaml.
env: lockedroom
stochastic: false
total_steps: 2000000
ablation: mrbt
seeds: auto        # gpu_seeds on an accelerator, cpu_seeds on the CPU
gpu_seeds: 4
cpu_seeds: 1
preset: fast

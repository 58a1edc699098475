# MiniGrid-DoorKey-16x16, 500 steps per episode (k=3 subtasks); stochastic (p=0.05 key drop / gripper opens) dynamics.
# The paper's budget and seeds (docs/reference.md). Spec: the drop-safe variant, whose reach-goal go-to mask
# also allows pickup: with the paper's masks a key dropped beyond the open doorway traps the agent
# (docs/verification.md, `python -m verify.stochastic_search env=doorkey`); spec=experiments/specs/doorkey.yaml
# gives the paper's masks.
env: doorkey
stochastic: true
total_steps: 1000000
ablation: mrbt
seeds: auto        # gpu_seeds on an accelerator, cpu_seeds on the CPU
gpu_seeds: 4
cpu_seeds: 1
preset: fast
spec: experiments/specs/doorkey_drop_safe.yaml

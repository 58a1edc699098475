# MiniGrid-LockedRoom 19x19, 190 steps per episode (k=4 subtasks, 36 task variants); stochastic (p=0.05 key drop / gripper opens) dynamics.
# The paper's budget and seeds (docs/reference.md). Spec: the drop-safe variant, whose reach-goal go-to mask
# also allows pickup: with the paper's masks a key dropped beyond the open doorway traps the agent
# (docs/verification.md, `python -m verify.stochastic_search env=lockedroom`); spec=experiments/specs/lockedroom.yaml
# gives the paper's masks.
env: lockedroom
stochastic: true
total_steps: 2000000
ablation: mrbt
seeds: auto        # gpu_seeds on an accelerator, cpu_seeds on the CPU
gpu_seeds: 4
cpu_seeds: 1
preset: fast
spec: experiments/specs/lockedroom_drop_safe.yaml

# DroneSupplier 24x24, 500 steps per episode (k=3 subtasks); stochastic (p=0.05 key drop / gripper opens) dynamics.
# The paper's budget and seeds (docs/reference.md); spec: experiments/specs/dronesupplier.yaml.
env: dronesupplier
stochastic: true
total_steps: 2000000
ablation: mrbt
seeds: auto        # gpu_seeds on an accelerator, cpu_seeds on the CPU
gpu_seeds: 4
cpu_seeds: 1
preset: fast

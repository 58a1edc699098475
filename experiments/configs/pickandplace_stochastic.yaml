# Fetch PickAndPlace (MJX on an accelerator, the C engine on a CPU), 100 steps per episode (k=2 subtasks); stochastic (p=0.05 key drop / gripper opens) dynamics.
# The paper's budget and seeds (docs/reference.md); spec: experiments/specs/pickandplace.yaml.
env: pickandplace
stochastic: true
total_steps: 5000000
ablation: mrbt
seeds: auto        # gpu_seeds on an accelerator, cpu_seeds on the CPU
gpu_seeds: 4
cpu_seeds: 1
preset: paper_vec  # the paper's update: 2,048 samples, minibatch 64, 10 epochs (mrbt_jax/ppo.py PRESETS)

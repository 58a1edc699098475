config:
  config: pickandplace2_stochastic
  env: pickandplace2
  stochastic: true
  env_kwargs: {}
  spec: null
  ablation: all
  total_steps: 5000000
  seeds: 1
  gpu_seeds: 4
  cpu_seeds: 1
  seed: 0
  preset: fast
  ppo:
    num_envs: 2048
    num_steps: 16
  eval_episodes: 100
  eval_greedy: false
  checkpoints: 4
  out: /root/out/runs
  name: pickandplace2_stochastic-all-5m
  progress: false
  devices: 1
  mesh: auto
  distributed: false
seeds: 1
device: gpu (NVIDIA H200)
ablations:
- task
- procedure
- rbt
- mrbt
ppo:
  total_steps: 5000000
  num_envs: 2048
  num_steps: 16
  minibatch_size: 512
  update_epochs: 4
  lr: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  adam_eps: 1.0e-05
  norm_adv: true
  anneal_lr: false
  window: 2048
  mission_vocab: 64
  compute_dtype: float32
spec: /work/main/experiments/specs/pickandplace2.yaml
jax: 0.11.2
placement: 1 device (NVIDIA H200)

config:
  config: doorkey_stochastic
  env: doorkey
  stochastic: true
  env_kwargs: {}
  spec: experiments/specs/doorkey_drop_safe.yaml
  ablation: mrbt
  total_steps: 1000000
  seeds: auto
  gpu_seeds: 4
  cpu_seeds: 1
  seed: 0
  preset: fast
  ppo: {}
  eval_episodes: 100
  eval_greedy: false
  checkpoints: 2
  out: prof_gpu
  name: doorkey_stochastic-mrbt-drop_safe
  progress: false
  devices: 1
  mesh: auto
  distributed: false
seeds: 4
device: gpu (NVIDIA H100 80GB HBM3)
ablations:
- mrbt
ppo:
  total_steps: 1000000
  num_envs: 32
  num_steps: 64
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
  mission_vocab: 17
spec: experiments/specs/doorkey_drop_safe.yaml
jax: 0.11.2
placement: 1 device (NVIDIA H100 80GB HBM3)

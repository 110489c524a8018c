# The paper's setting (Training Details; OVON's DAgRL values in shared/reference/ovon-and-habitat.md):
# d = 512, 4 layers, frozen SigLIP ViT-B/16 (256 px) image and text towers, 32 envs per GPU,
# 150M DAgger + 100M PPO env steps, context length l = 500 = rollout length, 16 mini-batches.
# SigLIP is read from the local HF cache only; point model.siglip_path at a directory otherwise.
model:
  backbone: wsla
  d_model: 512
  n_layers: 4
  context_length: 500
  prev_action_dim: 32
  image_encoder: siglip
  text_encoder: siglip
  siglip_path: google/siglip-base-patch16-256
  siglip_allow_download: false
sim:
  width: 256
  height: 256
  hfov: 79.0
  max_steps: 500
  success_distance: 0.25
  allow_sliding: true          # OVON's DAgger configs slide; evaluation does not (eval.allow_sliding)
rollout:
  num_envs: 32                 # per GPU
  length: null                 # = model.context_length
optim:
  lr: 2.5e-4
  eps: 1.0e-5
  max_grad_norm: 0.2
dagger:
  total_steps: 150000000
  expert: teacher
  beta: 0.0
  num_mini_batch: 16
ppo:
  total_steps: 100000000
  ppo_epoch: 1
  num_mini_batch: 16
  clip: 0.2
  value_loss_coef: 0.5
  entropy_coef: 0.01
  gamma: 0.99
  tau: 0.95
  lr: 1.5e-5
  linear_lr_decay: true
  critic_warmup_start: 500
  critic_update_start: 1000
  actor_warmup_start: 750
  actor_update_start: 1000
  reward:
    kind: ovon_finetune
    slack: -1.0e-3
    success: 5.0
    collision: -0.003
eval:
  interval_steps: 5000000
  episodes: 500
  num_envs: 32
  allow_sliding: false
checkpoint:
  interval_steps: 2000000
  keep_last: 2
out_dir: runs/paper
bf16: true

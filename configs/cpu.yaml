# Sized to learn on a 2-core CPU in minutes: small dims, offline encoders (trainable CNN + frozen
# MiniLM text), a low-resolution camera, a short context. Same recipe as `paper` otherwise.
model:
  backbone: wsla
  d_model: 64
  n_layers: 2
  context_length: 32
  prev_action_dim: 32
  image_encoder: cnn
  text_encoder: minilm
  cnn:
    channels: [16, 32, 32]
    kernel_sizes: [5, 3, 3]
    strides: [2, 2, 2]
    out_dim: 64
sim:
  width: 32
  height: 32
  hfov: 79.0
  max_steps: 500
  allow_sliding: true
rollout:
  num_envs: 8
  length: null                 # = model.context_length
optim:
  lr: 1.0e-3                   # small model, few updates: a larger step than the paper's 2.5e-4
  eps: 1.0e-5
  max_grad_norm: 0.5
dagger:
  total_steps: 200000
  expert: teacher
  beta: 0.0
  num_mini_batch: 2
ppo:
  total_steps: 0               # DAgger only by default on CPU; set e.g. ppo.total_steps=50000 to fine-tune
  num_mini_batch: 2
  lr: 1.0e-4
  critic_warmup_start: 0
  critic_update_start: 5
  actor_warmup_start: 3
  actor_update_start: 5
eval:
  interval_steps: 50000
  episodes: 50
  num_envs: 8
checkpoint:
  interval_steps: 50000
  keep_last: 2
stages: [dagger, ppo]
out_dir: runs/cpu
bf16: false
num_threads: 1                 # tiny ops: a second intra-op thread costs more than it gives (and the sim needs a core)

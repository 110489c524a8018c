# Smoke-test size (tests, CI): seconds, not a policy that learns.
extends: cpu
model:
  d_model: 16
  n_layers: 1
  context_length: 8
  text_encoder: hash
  text_dim: 16
  image_encoder: cnn         # the aligned tower needs 32x32 frames and MiniLM texts
  cnn:
    channels: [8, 8]
    kernel_sizes: [3, 3]
    strides: [2, 2]
    out_dim: 16
    goal_film: true
data:                        # the standard default dataset (the one the sim tests and CI generate), not cpu's
  max_start_distance: null
  sizes:
    train: [40, 50]
    val_seen: [10, 100]
    val_seen_synonyms: [10, 100]
    val_unseen: [10, 100]
sim:
  width: 16
  height: 16
  max_steps: 50
rollout:
  num_envs: 2
  compile_act: false         # compiling the acting step costs more than it saves in a smoke run
dagger:
  total_steps: 64
  inflection_weight: 1.0
ppo:
  total_steps: 64
  frozen_modules: [prev_action_embed, image_encoder]   # the CNN is frozen in RL, as OVON's encoders
  schedule_unit_steps: null    # boundaries in this preset's own updates (2 envs x 8 steps)
  critic_update_start: 2
  actor_warmup_start: 1
  actor_update_start: 2
eval:
  interval_steps: 0
  episodes: 2
  num_envs: 2
checkpoint:
  interval_steps: 0
out_dir: runs/tiny
num_threads: 1

# Sized to learn on a 2-core CPU in minutes: small dims, frozen offline encoders (the MiniLM-aligned
# image tower of lanav.encoders.aligned -- the embedded world's SigLIP, trained once and shipped --
# and frozen MiniLM text), a low-resolution camera, a short context, and a short-episode version of
# the embedded benchmark (same generator, homes style, vocabulary and splits; episodes start 1-3 m
# from a goal view point, so the goal is usually in sight after a few turns). DAgger with the
# oracle (on these episodes its labels are the most learnable), then PPO fine-tuning, as the paper, with a
# shaped reward: 41.7 +- 6.8 % SR over 3 seeds with compiled acting (AMD EPYC; 42.6 +- 3.2 acting eagerly, 42.6 +- 1.8
# with the chunked kernel before the fused CPU kernel) vs 19.6 +- 12.0 % for DAgger alone (README "Main job results").
# Image features are computed once per step at acting time and stored in the rollout; updates never
# run an encoder. The trainable goal-conditioned CNN stays available: model.image_encoder=cnn
# model.cnn.goal_film=true. lanav study trains on these episodes too (DAgger only unless its ppo_steps is
# set); OVON's full 1-30 m episodes are configs/cpu-long.yaml's.
model:
  backbone: wsla
  d_model: 64
  n_layers: 2
  context_length: 32
  prev_action_dim: 32
  image_encoder: aligned       # frozen; 32x32 input (the tower was trained at this camera)
  # the tower's hidden grid cell by cell (16 cells x 96) instead of its mean, each cell projected to 8 by
  # a trainable Linear + ReLU shared by the cells: where things are, not only what is in view (1,553
  # stored floats per step, 6.2 kB). Pilots (100k steps, 200 episodes, seeds 0 / 1): 19.5 / 17.0 % SR vs
  # 13.0 % (seed 0) for the mean-pooled features; this preset, 300k steps, 300 episodes, seeds 0 / 1 / 2:
  # 20.1 +- 6.8 % SR (mean-pooled: 11.7 +- 9.0 %); README "Main job results". Old checkpoints (pooled)
  # load with model.aligned_features=pooled model.aligned_cell_dim=0 (their saved config says so).
  aligned_features: grid
  aligned_cell_dim: 8
  text_encoder: minilm
  cnn:                         # used only with image_encoder: cnn
    channels: [16, 32, 32]
    kernel_sizes: [5, 3, 3]
    strides: [2, 2, 2]
    out_dim: 64
    goal_film: false           # true: stands in for SigLIP's image-text alignment (encoders/cnn.py)
data:
  max_start_distance: 3.0      # metres (OVON: 1-30 m); its own cached dataset
  sizes:                       # [homes, episodes per home]; train: 80 homes for diversity
    train: [80, 100]
    val_seen: [10, 100]
    val_seen_synonyms: [10, 100]
    val_unseen: [10, 100]
sim:
  width: 32
  height: 32
  hfov: 79.0
  max_steps: 500
  allow_sliding: true
rollout:
  num_envs: 32                 # batching the acting step amortises its per-call cost
  length: null                 # = model.context_length
  compile_act: true            # acting through torch.compile: ~2x faster acting at this size (README "Issue 11 part 3")
optim:
  lr: 1.0e-3                   # small model, few updates: a larger step than the paper's 2.5e-4
  eps: 1.0e-5
  max_grad_norm: 0.5
dagger:
  total_steps: 300000
  expert: oracle
  beta: 1.0                    # the expert drives at first ...
  beta_decay: 0.98             # ... and the student takes over (beta ~0.01 after 220 updates)
  epochs: 4                    # each rollout is reused: collection costs more than an update
  num_mini_batch: 4
  inflection_weight: 3.5       # Habitat-Web / PIRLNav (3.48): measured 13.0 % vs 4.5 % SR at 100k steps (pilots, 200 episodes)
ppo:
  # fine-tuning from the DAgger stage, as the paper and OVON: on the evaluated setting (no sliding), OVON's
  # fine-tune reward terms plus a progress shaping (reward: below). Pilots (OVON's sparse reward) from one DAgger
  # checkpoint (seed 0, Xeon, val_seen SR 19.3 %, 300 episodes): +200k steps 31.7 %; +600k at lr 1e-4 37.3 %, at
  # 3e-4 49.3 % (README "Main job results")
  total_steps: 600000
  num_mini_batch: 2
  lr: 3.0e-4                   # tuned for the small model (OVON: 1.5e-5); the critic starts at optim.lr
  # OVON's schedule shape (critic decays from optim.lr to lr, actor frozen then warmed up to lr, constant
  # after), compressed to 5 updates of this preset's batch (32 envs x l = 32 = 1,024 env steps)
  critic_warmup_start: 0
  critic_update_start: 5
  actor_warmup_start: 3
  actor_update_start: 5
  schedule_unit_steps: 1024
  frozen_modules: [prev_action_embed]   # as OVON; the aligned image tower is frozen throughout (with model.image_encoder=cnn add image_encoder)
  reward:
    # OVON's fine-tune terms (success +5, slack -1e-3, collision -0.003) plus the "progress" shaping: + the
    # decrease of the closest geodesic distance to a goal view point reached so far (never negative; PoliFormer /
    # SPOC). With OVON's sparse reward alone one seed of three collapsed on a 2-core AMD EPYC (seed 0: PPO's training
    # SR 0 from ~20k PPO steps on, entropy up, episodes ended by an early STOP: while successes are rare, stopping at
    # once returns ~0 and searching costs the slack); with the shaping, stopping early forfeits the approach's reward.
    # The same DAgger stages (bit-identical per seed), 300 val_seen episodes, seeds 0 / 1 / 2 on that EPYC: sparse
    # 0.0 / 43.7 / 25.3 % SR, progress 44.3 / 40.7 / 42.7 % (README "Main job results")
    kind: progress
eval:
  interval_steps: 0            # no validation during training (the training log has SR/SPL per update)
  episodes: 300
  num_envs: 32
checkpoint:
  interval_steps: 50000
  keep_last: 2
stages: [dagger, ppo]
out_dir: runs/cpu
bf16: false
num_threads: 1                 # tiny ops: a second intra-op thread costs more than it gives (and the sim needs a core)

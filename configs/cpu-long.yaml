# OVON-length episodes on a CPU (issue 11 part 5): the cpu preset's policy, encoders and camera on the
# embedded benchmark's full 1-30 m episodes (OVON's range), DAgger with OVON's exploring teacher (it
# explores a privileged top-down map until the goal is revealed, then heads for it: labels a student can
# follow from what it sees more often than the oracle's shortest path), then PPO fine-tuning with
# the distance-shaped reward. Sized for ~30 minutes of training on one core of a 2-core machine. Results, learning
# curves and where it fails: README "Long episodes (cpu-long)".
extends: cpu
model:
  context_length: 64           # longer episodes: a longer training window (rollout length follows it)
data:
  max_start_distance: null     # OVON: episodes start 1-30 m (geodesic) from the goal's nearest view point
dagger:
  # a curriculum: start from the main job's short-episode policy (`lanav train --preset cpu`, which writes
  # runs/cpu): it already recognises and approaches a goal in view, so this stage teaches the search
  init_from: runs/cpu
  total_steps: 600000
  expert: teacher
  beta_decay: 0.99             # 2,048 env steps per update: beta ~0.05 at the end of the stage (293 updates)
ppo:
  total_steps: 1200000
  # a dense reward: + the decrease of the geodesic distance to the goal's nearest view point each step
  # (besides success +5 and slack -1e-3). With OVON's sparse fine-tune reward a first run (1.2M DAgger +
  # 2M PPO steps) collapsed: with successes too rare to give advantages, the entropy bonus drove the
  # policy to uniform after ~1M PPO steps, whose random STOP ends episodes in ~4 steps (README "Long episodes (cpu-long)")
  reward:
    kind: distance
eval:
  episodes: 300
out_dir: runs/cpu-long

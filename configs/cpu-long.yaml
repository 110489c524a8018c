# OVON-length episodes on a CPU (issue 11 part 5): the cpu preset's policy, encoders and camera on the
# embedded benchmark's full 1-30 m episodes (OVON's range). A curriculum of two runs:
#     lanav train --preset cpu          # short 1-3 m episodes, writes runs/cpu (~8 min)
#     lanav train --preset cpu-long     # starts from runs/cpu (~37-46 min of training CPU on a 2-core AMD EPYC)
# then DAgger with OVON's exploring teacher (it explores a privileged top-down map until the goal is
# revealed, then heads for it), then PPO fine-tuning with the progress-shaped reward. Results, what was
# tried, learning curves and where it fails: README "Long episodes (cpu-long)".
extends: cpu
model:
  context_length: 64           # longer episodes: a longer training window (rollout length follows it)
data:
  max_start_distance: null     # OVON: episodes start 1-30 m (geodesic) from the goal's nearest view point
dagger:
  # a curriculum: start from the main job's short-episode policy (`lanav train --preset cpu`, which writes
  # runs/cpu): it already recognises and approaches a goal in view, so this stage teaches the search
  init_from: runs/cpu
  # 300k steps (2026-12-24): 3 seeds 13.0 +- 0.5 % SR vs 14.1 +- 3.0 % with 600k (beta_decay 0.99), paired -1.2 +- 1.5
  # points, within noise, for ~8 min less CPU: the curriculum fits 60 minutes on the 2-core AMD EPYC
  total_steps: 300000
  expert: teacher
  beta_decay: 0.98             # 2,048 env steps per update: beta ~0.05 at the end of the stage (147 updates)
  # (OVON's beta = 0, 3 seeds paired: DAgger-end training SR -8.3 +- 2.0 points, PPO's first 1M -2.9 +- 0.8, one
  # seed's PPO never found a goal; stopped, README "Long episodes": the teacher drives at first here)
ppo:
  # 1.2M steps gave 11.3 % SR (seed 0), the same run continued to 3M 17.0 % (README "Long episodes")
  total_steps: 3000000
  # the cpu preset's shaped reward (inherited, stated here): + the decrease of the closest geodesic distance to a
  # goal view point reached so far (never negative), besides success +5, slack -1e-3, collision -0.003. With OVON's
  # sparse fine-tune reward a first run collapsed (the entropy bonus drove the policy to uniform, whose random STOP
  # ends episodes in ~4 steps); with the "distance" shaping (+ d_{t-1} - d_t: every step away from a goal out of
  # sight is charged) 3 seeds gave 10.3 +- 3.4 % SR on all 1,000 val_seen episodes; with this "progress" shaping
  # (and the curriculum from the main job trained with it; DAgger 600k) seeds 0 / 1 / 2: 12.4 / 17.6 / 12.4 % = 14.1 +- 3.0 %, 2.5 +- 0.6 %
  # beyond 15 m (README "Long episodes (cpu-long)")
  # (+ an exploration reward, ppo.reward.coverage=0.1 per new 1 m cell, 3 seeds: 12.7 +- 1.4 %, no gain: off here)
  # (+ the teacher's DAgger loss on PPO's rollouts, ppo.expert_coef=0.2, 3 seeds: training SR -3.7 +- 0.8 points at 1.2M, stopped)
  # (ppo.linear_lr_decay=true, 3 seeds bitwise paired with the constant lr: 11.1 +- 1.2 % SR, paired -1.8 +- 0.6 points: off here)
  reward:
    kind: progress
eval:
  # the whole val_seen split (10 homes x 100): its first 300 episodes (3 homes) are easier here (SR 13.8 vs
  # 10.3 % over 3 seeds), so the final evaluation reads all 1,000
  episodes: 1000
out_dir: runs/cpu-long

# habitat-baselines' own trainers (ppo / ddppo / ver) on LANav's embedded simulator registered in habitat,
# training a LANav policy (LANavNetPolicy) with the rollout-start-state storage. Run with
#   lanav habitat baselines configs/habitat/baselines_embedded.yaml [KEY=VALUE ...]
# (docs/habitat.md, "habitat-baselines"). Composed from habitat-lab's and habitat-baselines' structured
# configs (habitat-baselines' wheel ships no experiment YAMLs). Paths are relative to the working directory.
# @package _global_
defaults:
  - /habitat: habitat_config_base
  - /habitat/task: task_config_base         # habitat's ObjectNav-v1 task as objectnav.yaml, with the goal as
  - /habitat/task/actions:                   # OVON's embedding sensor and no GPS / compass (paper eq. 1)
      - stop
      - move_forward
      - turn_left
      - turn_right
      - look_up
      - look_down
  - /habitat/task/measurements:
      - distance_to_goal
      - success
      - spl
      - soft_spl
      - distance_to_goal_reward
  - /habitat/task/lab_sensors:
      - clip_objectgoal_sensor               # LANav's ClipObjectGoalSensor (registered by lanav.habitat.goal_sensor)
  - /habitat/simulator/sensor_setups@habitat.simulator.agents.main_agent: rgb_agent
  - /habitat/dataset/objectnav: hm3d
  - /habitat_baselines: habitat_baselines_rl_config_base
  - /habitat_baselines/rl/policy@habitat_baselines.rl.policy.main_agent: policy_base
  - _self_

# the LANav model the policy builds (lanav.config: a preset name or YAML path, its model.backbone, then
# further key=value overrides of lanav.config)
lanav:
  preset: tiny
  backbone: wsla
  overrides: []

habitat:
  seed: 0
  environment:
    max_episode_steps: 50
    iterator_options:
      max_scene_repeat_steps: -1
  simulator:
    type: LANavEmbeddedSim-v0
    forward_step_size: 0.25
    turn_angle: 30
    habitat_sim_v0:
      allow_sliding: true
    agents:
      main_agent:
        height: 0.88
        radius: 0.18
        sim_sensors:
          rgb_sensor:
            width: 16
            height: 16
            hfov: 79
            position: [0.0, 0.88, 0.0]
  dataset:
    type: LANavOVON-v1
    split: train
    data_path: data/lanav_embedded/{split}/{split}.json.gz
    scenes_dir: data/lanav_embedded/scenes
  task:
    type: ObjectNav-v1
    goal_sensor_uuid: clip_objectgoal
    lab_sensors:
      clip_objectgoal_sensor:
        cache: data/lanav_embedded/goal_cache.pkl
    actions:
      look_up:
        type: LANavLookUpAction
        tilt_angle: 30
      look_down:
        type: LANavLookDownAction
        tilt_angle: 30
    measurements:
      distance_to_goal:
        distance_to: VIEW_POINTS
      success:
        success_distance: 1.0
    reward_measure: distance_to_goal_reward
    success_measure: success
    success_reward: 2.5
    slack_reward: -0.001
    end_on_success: false

habitat_baselines:
  trainer_name: ppo
  rollout_storage_name: LANavRolloutStorage
  torch_gpu_id: 0
  num_environments: 2
  num_updates: 3
  total_num_steps: -1.0
  num_checkpoints: -1
  checkpoint_interval: 1000000
  log_interval: 1
  verbose: false
  tensorboard_dir: runs/habitat_baselines/tb
  checkpoint_folder: runs/habitat_baselines/checkpoints
  log_file: runs/habitat_baselines/train.log
  force_torch_single_threaded: true
  rl:
    agent:
      type: LANavAgentAccessMgr
    policy:
      main_agent:
        name: LANavNetPolicy
    ddppo:
      train_encoder: true          # the LANav policy runs its own encoders (frozen ones stay frozen)
      reset_critic: false          # LANav initialises its own critic (habitat would re-init a CriticHead)
    ppo:
      num_steps: 8                 # the rollout chunk T (LANav: the context length l)
      ppo_epoch: 2
      num_mini_batch: 2
      clip_param: 0.2
      value_loss_coef: 0.5
      entropy_coef: 0.01
      lr: 2.5e-4
      eps: 1.0e-5
      max_grad_norm: 0.5
      use_gae: true
      gamma: 0.99
      tau: 0.95
      use_linear_lr_decay: false
      use_normalized_advantage: true
      use_double_buffered_sampler: false
    ver:
      variable_experience: false   # LANavVERRolloutStorage keeps the rollout-start state only (docs/habitat.md)
      num_inference_workers: 1
      overlap_rollouts_and_learn: false

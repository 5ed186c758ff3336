# The simulated Pioneer 3-DX, single-object arena (thesis Ch.4), with perception and the
# exploring learner. ROS 2 parameter-file form: used by --params-file, the launch files and
# the core (smc_ros.config.load_node_params). Every parameter is described by
# 'ros2 param describe <node> <name>' and in README.md.
/**:
  ros__parameters:
    use_sim_time: true          # the sim node publishes /clock; its own timer is steady-clock

/**/sim_node:
  ros__parameters:
    control_rate: 50.0
    camera_rate: 15.0
    cmd_timeout: 0.5
    real_time_factor: 1.0
    seed: 0
    world:
      arena: single_object
      image_width: 160
      image_height: 120
      hfov_deg: 60.0

/**/perception_node:
  ros__parameters:
    colour:
      hue_bins: 12
      min_saturation: 0.45
      min_area: 0.001

/**/learner_node:
  ros__parameters:
    rate: 10.0
    input_timeout: 1.0
    model_path: ''              # set to a .sqlite file to keep (and continue) the model
    goal_pause: 5.0
    learner:
      policy: smdp              # smdp | random | qlearning | explore
      r_state: 0.05
      r_size: 0.4               # distributed: radius max(r_state, r_size*sqrt(area))
      d_max: 6.0
      persist: true             # distributed: keep the held action among equal ones
      gamma: 0.96
      epoch_cost: 0.5           # s charged per decision in the discount (stops dithering)
      q_untried: 0.5
      epsilon: 0.05
      random_hold: 0.0          # policy random: > 0 holds each action ~this long (s)
      stall_retry: true         # give up on an action that changed nothing for stall_time
      stall_time: 16.0          # s (one turn of the rotate primitives is 15.7 s)
      seed: 0
    goal:
      kind: beam                # beam | marker_at | avoid

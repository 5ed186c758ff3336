# A real Pioneer 3-DX with a ROS 2 driver: wall time, gentler exploration.
/**/perception_node:
  ros__parameters:
    use_sim_time: false
    colour:
      hue_bins: 12
      min_saturation: 0.5
      min_area: 0.002
      blur_px: 3            # a real camera's noise splits regions without it (docs/parameters.md)

/**/learner_node:
  ros__parameters:
    use_sim_time: false
    rate: 10.0
    input_timeout: 0.5
    hold_min: 1.0
    hold_max: 3.0
    primitive_names: [forward, backward, rotate_left, rotate_right]
    primitive_v: [0.15, -0.1, 0.0, 0.0]
    primitive_omega: [0.0, 0.0, 0.4, -0.4]

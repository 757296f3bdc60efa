# ROS parameter file of the estimator node: the particle filter's parameters
# (planar_batting_ros/core/estimator.py, EstimatorConfig, where each is documented and its range
# is given). Use: ros2 run planar_batting_ros estimator --ros-args --params-file <this file>.
# test/core/test_config.py checks that these values are the dataclass's defaults.
estimator:
  ros__parameters:
    particle_count: 2000
    process_noise_stddev: 0.0001
    likelihood_floor: 0.001
    resample_threshold: 0.5
    resampling: systematic
    roughening: 0.6
    centre_roughening: 2.25
    roughening_floor: [0.001, 0.001, 0.005, 0.002, 0.002, 0.01]
    recovery_slow_rate: 0.01
    recovery_fast_rate: 0.1
    recovery_ratio: 0.5
    max_injection: 0.3
    initial_injection: 0.5
    initial_frames: 10
    prior_speed: 1.0
    prior_spin: 2.0
    max_prediction_step: 0.02
    tempering_stages: 4
    move_budget: 10000
    move_steps: 1
    spin_walk: 0.0
    search_members: 4
    search_spin: 6.0
    random_seed: -1

# ROS parameter file of one trial of the whole graph: `make run` / `planar-batting run`, and
# launch/planar_batting.launch.py. Every node gets this file (--params-file); its command-line
# options (--strategy, --duration, --world, --particles, --seed, --real-time-factor, --paced)
# override the values here, and the bring-up writes the parameters it used to
# <output>/parameters.yaml.
#
# Sections are keyed /**/<node name> so they apply under any namespace (--namespace /rig1):
# a plain `world_sim:` key matches /world_sim only. The camera processes are named
# camera_<name> after the cameras of the world file; their section here is `camera`, which the
# bring-up copies to each /**/camera_<name> (rcl's keys take no partial wildcards). The
# estimator's filter parameters stay in config/estimator.yaml (read under this file's
# estimator section). The bring-up adds world_config (--world, default the installed
# config/world.yaml) to every section. Every node but world_sim, which is the clock, runs on
# sim time (use_sim_time).
/**/world_sim:
  ros__parameters:
    # Sim time waits for the planner: it runs at most one camera frame ahead of the newest
    # belief the planner has handled, so a decision takes no sim time, as in Table I's lockstep
    # runs (--no-paced, or '': by the wall clock alone, and a decision of seconds strikes late).
    paced_by: planner/status
    # Sim seconds per wall second at most (paced, the graph may run slower).
    real_time_factor: 1.0
    duration: 60.0
    random_seed: 0
    impact_noise: true
    # The bring-up fills wait_for_subscribers in with the topics of the nodes it started, so
    # sim time starts once every node is subscribed; this is how long world_sim waits at most
    # (start-up compiles or loads the numba kernels in every node: seconds, more when loaded).
    wait_timeout: 180.0
/**/camera:
  ros__parameters:
    use_sim_time: true
    random_seed: 1
/**/estimator:
  ros__parameters:
    use_sim_time: true
    particle_count: 2000
    random_seed: 3
/**/planner:
  ros__parameters:
    use_sim_time: true
    strategy: B
    random_seed: 2
/**/bat_controller:
  ros__parameters:
    use_sim_time: true
/**/recorder:
  ros__parameters:
    use_sim_time: true
    compression: zstd

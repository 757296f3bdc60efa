# The paper's literal world (Fu et al. 2007, §VI-A): the default world of config/world.yaml
# but for the camera, which is the paper's single side camera with endpoint noise 0.1. With it
# no estimator can localize the object in flight (DESIGN §3; doc/estimation.md has the bounds).
# Use: world_config:=<this file>, or --world config/paper_world.yaml for the commands.
cameras:
- name: side
  center: [-8.0, 2.5]
  direction: [1.0, 0.0]
  focal_length: 1.5
  screen_half_width: 1.0
  noise_stddev: 0.1
  rate: 50.0

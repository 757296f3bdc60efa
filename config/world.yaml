# The world of DESIGN §3: SI units, world frame at the bat joint, x right, y up.
# Mirrors planar_batting_ros/core/config.py's defaults (test/core/test_config.py checks that
# they agree); any key left out takes its default, and a list (walls, cameras) replaces the
# default list whole. Walls run clockwise: the table is on their right. Angles in radians.
# Numbers are finite (no .inf or .nan); write 1.0e-4, not 1e-4 (YAML 1.1 reads that as text).
gravity: [0.0, -1.0]
restitution: 0.95
tangential_restitution: 0.75
friction: 0.8
impulse_noise_stddev: 0.0001
resting_speed: 0.01
walls:
- name: left
  start: [-0.3, -5.0]
  end: [-0.3, 8.0]
- name: ceiling
  start: [-0.3, 8.0]
  end: [8.5, 8.0]
- name: right
  start: [8.5, 8.0]
  end: [8.5, -5.0]
drain_height: -5.0
density: 0.0025
bat: {length: 6.5, angle_min: -0.5235987755982988, angle_max: 0.5235987755982988,
  velocity_limit: 1.0, acceleration_limit: 4.0}
goal:
  center: [7.0, 3.0]
  radius: 0.8
  deltas: [0.07, 0.08, 0.09, 0.1, 0.11, 0.12, 0.13, 0.14, 0.15]
# Planar pinhole cameras: optical axis along `direction`, screen axis that turned +90 degrees,
# screen u in [-screen_half_width, screen_half_width], endpoint noise in screen units. A camera
# names at least name, center and direction; the name (letters, digits, underscores, a letter
# first) is its topic's: camera/<name>/segment.
cameras:
- name: side
  center: [-8.0, 2.5]
  direction: [1.0, 0.0]
  focal_length: 1.5
  screen_half_width: 1.0
  noise_stddev: 0.01
  rate: 50.0
- name: overhead
  center: [4.1, 14.0]
  direction: [0.0, -1.0]
  focal_length: 1.2
  screen_half_width: 1.0
  noise_stddev: 0.01
  rate: 50.0
serve:
  x_range: [1.0, 6.0]
  y_range: [3.0, 7.0]
  speed_range: 0.5
  spin_range: 1.0
  delay_after_drain: 2.0
trial_duration: 200.0

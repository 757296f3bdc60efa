# Planar state of the batted object (true state from world_sim, or an estimate).
# Planar world frame: origin at the bat joint, x right, y up (header.frame_id, usually "world").

std_msgs/Header header

# false while no object is on the table (after a drain, until the next serve); the other fields
# then repeat the last state. Added beyond DESIGN Sec. 4 so the camera can report "not visible"
# from the same stream [1]
bool in_play

# shape identifier, an index into the shape table of config/world.yaml (0..6) [1]
uint8 shape_id

# x position of the centre of mass in the world frame [m]
float64 x
# y position of the centre of mass in the world frame [m]
float64 y
# orientation of the body frame relative to the world x axis, counter-clockwise [rad]
float64 phi
# x velocity of the centre of mass in the world frame [m/s]
float64 vx
# y velocity of the centre of mass in the world frame [m/s]
float64 vy
# angular velocity about the centre of mass, counter-clockwise positive [rad/s]
float64 omega

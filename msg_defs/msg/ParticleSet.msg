# The estimator's particle set, as parallel arrays of equal length N (one entry per particle).
# States are in the world frame (header.frame_id), origin at the bat joint, x right, y up.

std_msgs/Header header

# x position of each particle's centre of mass in the world frame [m]
float64[] x
# y position of each particle's centre of mass in the world frame [m]
float64[] y
# orientation of each particle's body frame relative to the world x axis [rad]
float64[] phi
# x velocity of each particle's centre of mass in the world frame [m/s]
float64[] vx
# y velocity of each particle's centre of mass in the world frame [m/s]
float64[] vy
# angular velocity of each particle about its centre of mass, counter-clockwise [rad/s]
float64[] omega
# normalised weight of each particle; the weights sum to 1 [1]
float64[] weight
# shape identifier of each particle, an index into the shape table [1]
uint8[] shape_id

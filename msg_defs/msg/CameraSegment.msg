# One reading of the planar (1-D) pinhole camera: the object's silhouette as an interval
# [u_min, u_max] on the camera's screen axis. Frame: the camera frame (header.frame_id),
# optical axis along the camera's +x, screen axis along its +y; u = f * y_c / x_c.

std_msgs/Header header

# true when any part of the silhouette falls on the screen (u in [-1, 1]) [1]
bool visible
# lower endpoint of the silhouette on the screen axis, screen coordinates [1]
float64 u_min
# upper endpoint of the silhouette on the screen axis, screen coordinates [1]
float64 u_max
# standard deviation of the Gaussian noise on each endpoint, screen coordinates [1]
float64 noise_stddev

# Summary of the estimator's belief after one update (paper Sec. IV).
# Positions in the world frame (header.frame_id), origin at the bat joint, x right, y up.

std_msgs/Header header

# the most likely particle (highest weight before resampling), world frame
ObjectState best
# weighted mean of the particle set (phi as a circular mean, shape_id the most probable), world frame
ObjectState mean

# covariance of the particles' (x, y) centre-of-mass position, row-major 2x2 [m^2]
float64[4] position_covariance
# entropy of the Gaussian fitted to the particles' (x, y), Eq. (11) corrected:
# 1 + log(2 pi) + 0.5 log det(covariance) [nat]
float64 entropy
# posterior probability of each shape, indexed by shape_id; sums to 1 [1]
float64[] shape_probability
# effective sample size of the weights before resampling, 1 / sum(w^2) [particles]
float64 effective_sample_size
# number of particles in the set [particles]
uint32 particle_count
# number of camera readings rejected so far (malformed, or too unlikely under every particle);
# added beyond DESIGN Sec. 4 because the estimator counts them and tools should see it [1]
uint32 rejected_measurement_count

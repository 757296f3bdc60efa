# What the planner wants the bat to do next (paper Sec. V-VI).
# Angles are the bat joint angle theta, 0 along world +x, counter-clockwise positive.

# hold the current joint angle
uint8 MODE_HOLD=0
# cyclic controller theta(t) = amplitude * sin(angular_frequency * (t - start_time))
uint8 MODE_SINUSOID=1
# reach (strike_angle, strike_angular_velocity) at strike_time
uint8 MODE_STRIKE=2

std_msgs/Header header

# one of the MODE_* constants above [1]
uint8 mode
# name of the strategy that produced the plan, as in Table I ("A" .. "J")
string strategy

# amplitude of the sinusoid (MODE_SINUSOID) [rad]
float64 amplitude
# angular frequency omega of the sinusoid (MODE_SINUSOID) [rad/s]
float64 angular_frequency
# time at which the sinusoid starts (MODE_SINUSOID), on the ROS clock (sim time in simulation)
builtin_interfaces/Time start_time
# time at which the sinusoid ends (MODE_SINUSOID), on the ROS clock
builtin_interfaces/Time end_time

# predicted time of the bat contact (MODE_STRIKE), on the ROS clock
builtin_interfaces/Time strike_time
# bat joint angle at the contact (MODE_STRIKE) [rad]
float64 strike_angle
# bat joint angular velocity at the contact (MODE_STRIKE) [rad/s]
float64 strike_angular_velocity

# expected cost of the plan: expected squared distance of the centre of mass to the goal [m^2]
float64 expected_cost
# wall-clock time the planner spent computing this plan [s]
float64 planning_time

# The planner's progress: the newest belief it has handled, whether or not it made a new plan of
# it. A simulation paced by the planner (world_sim's parameter paced_by) holds sim time until
# the planner has caught up, so that a decision takes no sim time, as in Table I's lockstep runs.

# stamp: the stamp of that belief, on the ROS clock (sim time in simulation)
std_msgs/Header header

# wall-clock time the planner spent on that belief [s]
float64 planning_time

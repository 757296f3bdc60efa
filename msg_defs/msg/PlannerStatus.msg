# The planner's progress: the newest belief it has handled, whether or not it made a new plan of
# it. A simulation paced by the planner (world_sim's parameter paced_by) holds sim time until
# the planner has caught up, so that a decision takes no sim time, as in Table I's lockstep runs.
# Published once per belief handled, and again every quarter second while the planner is idle:
# a paced world_sim whose pacer stays idle without catching up (a camera frame or a belief that
# never reached it) moves on a frame instead of holding for good.

# stamp: the stamp of that belief, on the ROS clock (sim time in simulation)
std_msgs/Header header

# wall-clock time the planner spent on that belief [s] (0 when idle repeats the stamp)
float64 planning_time

# true: nothing was left to decide on when this was sent (no decision running or waiting) [1]
bool idle

# A discrete event of the simulated world, for scoring, logs and plots (simulator-only topic).
# header.stamp is the time of the event (sim time); positions in the world frame
# (header.frame_id), origin at the bat joint, x right, y up.

# the object hit the bat
uint8 KIND_IMPACT_BAT=0
# the object hit a wall or the ceiling
uint8 KIND_IMPACT_WALL=1
# the object's centre of mass came within delta of the goal centre
uint8 KIND_GOAL_PASS=2
# the object left the table through the open bottom
uint8 KIND_DRAIN=3
# a new object was served
uint8 KIND_SERVE=4

std_msgs/Header header

# one of the KIND_* constants above [1]
uint8 kind
# x position of the event (contact point, or centre of mass for GOAL_PASS, DRAIN, SERVE) [m]
float64 x
# y position of the event (contact point, or centre of mass for GOAL_PASS, DRAIN, SERVE) [m]
float64 y
# free-form human-readable detail (e.g. "wall=left", "delta=0.10", "shape_id=3")
string detail

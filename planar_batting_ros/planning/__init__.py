"""ROS-free planning (paper §V-VI): the cyclic and open-loop bats, information gain, batting to
the goal, the strike trajectory and the bat controller that executes plans within the joint's
limits."""

# @package _global_
# the paper's swarm: 4 robots in 1 m x 1 m (no change to the defaults)

# @package _global_
# 1000 robots at the paper's density (4 per m^2), tiles kept at 6.25 cm
robot:
  n: 1000
  placement: sequential
arena:
  size_m: 15.8125
  tiles: 253

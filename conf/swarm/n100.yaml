# @package _global_
# 100 robots at the paper's density (4 per m^2), tiles kept at 6.25 cm
robot:
  n: 100
  placement: sequential
arena:
  size_m: 5.0
  tiles: 80

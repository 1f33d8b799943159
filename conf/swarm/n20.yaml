# @package _global_
# 20 robots at the paper's density (4 per m^2), tiles kept at 6.25 cm, with the paper's radio
# (unlimited range: every robot of a 2.25 m arena hears every other, as the paper's four do in 1 m)
robot:
  n: 20
  placement: sequential
arena:
  size_m: 2.25
  tiles: 36

# @package _global_
# 100 robots at the paper's density (4 per m^2), tiles kept at 6.25 cm, with local radio (comms=local:
# 0.1 m, Kilobot-like: robots exchange messages when they meet, as in most collective-perception studies)
defaults:
  - override /comms: local
robot:
  n: 100
  placement: sequential
arena:
  size_m: 5.0
  tiles: 80

defaults:
  - controller_schema
  - _self_

# the paper's empirical particle p = (282, 564, 50, 0), u- (Table II)
name: empirical
tau: 282
s: 564
d_mm: 50.0
h: 0
feedback: false

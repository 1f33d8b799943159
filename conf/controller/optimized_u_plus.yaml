defaults:
  - controller_schema
  - _self_

# the paper's optimum with positive feedback p*_{u+} = (57, 912, 51, 10) (Table II)
name: optimized_u_plus
tau: 57
s: 912
d_mm: 51.0
h: 10
feedback: true

defaults:
  - controller_schema
  - _self_

# the paper's optimum without positive feedback p*_{u-} = (56, 178, 29, 17) (Table II)
name: optimized_u_minus
tau: 56
s: 178
d_mm: 29.0
h: 17
feedback: false

defaults:
  - sim_schema
  - _self_

# 8 ms steps, 3600 s runs (SPEC 2)
dt_s: 0.008
duration_s: 3600.0

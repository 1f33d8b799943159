defaults:
  - fitness_schema
  - _self_

# penalty 3600 + 100 * n_robots s for a wrong decision (SPEC 6)
penalty_s: null
penalty_base_s: 3600.0
penalty_per_robot_s: 100.0
gamma: 1.1

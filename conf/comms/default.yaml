defaults:
  - comms_schema
  - _self_

# broadcast radio: latency 1 step, unlimited range, no drops (SPEC 5)
latency_steps: 1
range_m: null
drop_prob: 0.0

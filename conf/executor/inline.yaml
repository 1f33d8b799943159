defaults:
  - executor_schema
  - _self_

# every evaluation in the calling process (debugging, tiny objectives)
kind: inline
workers: 1
mp_context: spawn

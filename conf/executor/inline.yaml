defaults:
  - executor_schema
  - _self_

# every task in the calling process (debugging, tiny objectives); numba uses sim.threads (null: all cores)
kind: inline
workers: 1
mp_context: spawn

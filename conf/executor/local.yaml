defaults:
  - executor_schema
  - _self_

# a process pool on this machine; each task is one batched engine call (a chunk of runs), with
# os.cpu_count() // workers numba threads per process unless sim.threads says otherwise
kind: local
workers: null  # null: os.cpu_count()
mp_context: spawn

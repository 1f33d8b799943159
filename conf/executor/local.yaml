defaults:
  - executor_schema
  - _self_

# a process pool on this machine, one chunk of (particle, seed) runs per worker per iteration
kind: local
workers: null  # null: os.cpu_count()
mp_context: spawn

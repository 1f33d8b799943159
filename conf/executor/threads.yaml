defaults:
  - executor_schema
  - _self_

# a pool of threads in this process; each task is one batched engine call (a chunk of runs) on
# os.cpu_count() // workers numba threads unless sim.threads says otherwise. The kernel releases the GIL:
# the chunks run side by side while this process writes the store, nothing is pickled, no process started
kind: threads
workers: null  # null: os.cpu_count()

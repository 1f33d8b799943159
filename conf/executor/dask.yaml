defaults:
  - executor_schema
  - _self_

# Dask distributed: tasks (chunks of runs, one batched engine call each, 1 numba thread) go to
# distributed.Client(...).get_executor(). With no address and no scheduler_file, a LocalCluster of
# `workers` single-threaded worker processes is started on this machine. Only this process writes
# the store; a lost worker's tasks are re-run by the scheduler on the others.
kind: dask
address: null  # tcp://HOST:PORT of a running `dask scheduler`
scheduler_file: null  # or the file of `dask scheduler --scheduler-file F` (shared filesystem)
workers: null  # LocalCluster only; null: os.cpu_count()
connect_timeout_s: 10  # unreachable scheduler: one-line error (exit 2) after this long, nothing written
workers_timeout_s: 60  # no worker joined after this long: one-line error (exit 2)
retries: 1  # re-runs of a task that raised
warmup: true  # compile/load the numba cache here, then on every worker, before the fan-out

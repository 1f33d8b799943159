# `abm bench`: canonical scenario (4 robots, 3600 s) timings; JSON under outputs/bench/.
defaults:
  - bench_schema
  - arena: default
  - robot: rovable
  - comms: default
  - sim: default
  - fitness: chiu2023
  - swarm: canonical
  - _self_
  - override hydra/job_logging: stdout

# whole-command overhead: `abm run n_seeds=<command_overhead_runs>` of duration_s runs, timed as a
# subprocess, vs its kernel calls in-process (target <= 1.05x, issue 30); quick: command_overhead_runs=128
command_overhead: true
command_overhead_runs: 1024
command_overhead_repeat: 3
# event-kernel thread scaling: one batch of thread_scaling_runs runs on 1 thread vs thread_scaling_threads
# (null: every core; target >= 1.85x on 2 cores)
thread_scaling: true
thread_scaling_runs: 128
thread_scaling_threads: null
thread_scaling_repeat: 2

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

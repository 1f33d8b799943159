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

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

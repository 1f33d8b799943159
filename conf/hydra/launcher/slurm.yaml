# SLURM via submitit: `abm run -m ... hydra/launcher=slurm` (or `abm evaluate -m ...`) submits one
# job per sweep point as a SLURM job array. Every job writes its own part files into the shared
# store.root (SPEC 10), so all sweep points land in one store. Override per cluster, e.g.
#   hydra.launcher.partition=compute hydra.launcher.account=myproj hydra.launcher.timeout_min=240
# sim.threads defaults to all cores the job sees, so cpus_per_task is what a job simulates on. Keep the
# repository (and its numba cache in abm/__pycache__) on the shared filesystem: compiled once, loaded everywhere.
defaults:
  - submitit_slurm

timeout_min: 120  # wall-clock limit per job (minutes)
cpus_per_task: 16  # numba threads per job (sim.threads: null uses them all)
tasks_per_node: 1
nodes: 1
mem_gb: 16
partition: null  # the cluster's default partition
array_parallelism: 64  # at most this many sweep points running at once
max_num_timeout: 0  # no automatic resubmission (abm evaluate resumes by itself when re-run)
name: abm  # SLURM job name
setup: null  # shell lines run in each job first, e.g. ["source /path/to/abm/.venv/bin/activate"]

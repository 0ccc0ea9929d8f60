# @package hydra.launcher
# The same sweeps on a SLURM cluster, through the Hydra Submitit launcher
# (pip install -e ".[cluster]"); set partition (and account) for your site:
#   psmkit run -m experiment=sweep hydra/launcher=slurm hydra.launcher.partition=cpu
defaults:
  - submitit_slurm

timeout_min: 30
cpus_per_task: 2
mem_gb: 8
tasks_per_node: 1
nodes: 1
partition: null

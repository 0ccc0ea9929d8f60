# @package hydra.launcher
# The same sweeps on an existing Ray cluster, through the Hydra Ray launcher
# (pip install -e ".[cluster]"). Connects to the cluster this machine belongs to
# (`ray start --head` or `ray up`); each job gets 2 CPUs.
#   psmkit run -m experiment=sweep hydra/launcher=ray_cluster
defaults:
  - ray

ray:
  init:
    address: auto
  remote:
    num_cpus: 2

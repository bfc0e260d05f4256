# The submitit engine on this machine (the SLURM path without a cluster; used by the tests).
# Extends the plugin's own schema (submitit_local) and states what differs; a file named submitit_local.yaml
# would shadow it (Hydra's deprecated automatic schema matching), hence the name.
defaults:
  - submitit_local
  - _self_

cpus_per_task: 1
gpus_per_node: 0
mem_gb: 4

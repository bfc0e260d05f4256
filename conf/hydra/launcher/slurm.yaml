# SLURM cluster (hydra-submitit-launcher): one job per sweep point, e.g.
# `python -m platform.train -m +exp=horizon_sweep hydra/launcher=slurm hydra.launcher.partition=cpu`
# Extends the plugin's own schema (submitit_slurm) and states what differs; a file named submitit_slurm.yaml
# would shadow it (Hydra's deprecated automatic schema matching), hence the name.
# Give each job the cores its env steps on: env.threads = cpus_per_task.
defaults:
  - submitit_slurm
  - _self_

timeout_min: 180  # minutes a job may run before SLURM stops it (a requeue resumes it)
cpus_per_task: 8
mem_gb: 16
max_num_timeout: 3  # requeue on preemption; training resumes from its checkpoints
array_parallelism: 64  # jobs of one sweep running at once

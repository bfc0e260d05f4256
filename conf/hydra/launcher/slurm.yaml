# SLURM cluster (hydra-submitit-launcher): one job per sweep point, e.g.
# `python -m platform.train -m +exp=horizon_sweep hydra/launcher=submitit_slurm hydra.launcher.partition=cpu`
# Give each job the cores its env steps on: env.threads = cpus_per_task.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 180
cpus_per_task: 8
gpus_per_node: null
tasks_per_node: 1
mem_gb: 16
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
partition: null
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
signal_delay_s: 120
max_num_timeout: 3  # requeue on preemption; training resumes from its checkpoints
additional_parameters: {}
array_parallelism: 64
setup: null

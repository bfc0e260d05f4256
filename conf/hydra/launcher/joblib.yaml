# Local multirun (hydra-joblib-launcher): jobs in parallel processes. Cores are divided among the
# jobs by each job's env.threads and trainer.torch_threads (the sweep presets: 2 jobs x 1 thread).
_target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
n_jobs: 2
backend: null
prefer: processes
require: null
verbose: 0
timeout: null
pre_dispatch: 2*n_jobs
batch_size: auto
temp_folder: null
max_nbytes: null
mmap_mode: r

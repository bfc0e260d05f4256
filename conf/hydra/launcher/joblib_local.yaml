# Local multirun on Hydra's joblib launcher (hydra-joblib-launcher): its own schema, with the number
# of parallel jobs for this 2-core machine. Cores are divided among the jobs by each job's env.threads
# and trainer.torch_threads (the sweep presets: 2 jobs x 1 thread). A file named joblib.yaml would
# shadow the plugin's schema (Hydra's deprecated automatic schema matching), hence the name.
defaults:
  - joblib
  - _self_

n_jobs: 2

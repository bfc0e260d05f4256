# Root config: `python -m platform.train` composes this, an `exp/` preset states what differs.
defaults:
  - task: imitation
  - robot: go1
  - randomization: paper
  - reference: default
  - motion: default
  - model: lstm
  - algo: ppo
  - logger: wandb
  - trainer: default
  - _self_

seed: 0
# resume: a previous run directory; training continues from its last checkpoint.
resume: null

env:
  num_envs: 256  # B: environments stepped together
  threads: 2  # MuJoCo stepping threads (default: this machine's 2 cores)
  device: cpu
  torch_threads: 1  # torch threads inside env step/reset (envs/README.md: TorchRL's small ops vs MuJoCo's threads)

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
  callbacks:
    check_before_run:  # the training's checks before Hydra writes into the run folder (platform/train.py)
      _target_: platform.train.CheckBeforeRun

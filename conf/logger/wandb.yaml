# Weights & Biases (platform/learning/logging.py): offline unless W&B finds a login (`wandb login`); `wandb sync` later.
backend: wandb
project: go1-motor-skills
entity: null
mode: null  # null: W&B's own mode setting if set (WANDB_MODE, `wandb offline`/`wandb online`), else online when W&B finds credentials, else offline
group: null  # null: the sweep directory name inside a multirun
video_every: 0  # an evaluation video every K iterations (0: never), written at the rate it is rendered (real time)
video_steps: 300  # policy steps per video (100 Hz: 3 s)
video_width: 320
video_height: 240
skill_videos: false  # with trainer.skills_every: at each round of skill trials, one MP4 per skill (the first failed trial, else trial 0; the reference beside it) in <run_dir>/videos/ and on W&B as video/<skill>

# Weights & Biases: offline unless you are logged in (`wandb login`); `wandb sync` later.
backend: wandb
project: go1-motor-skills
entity: null
mode: null  # null: WANDB_MODE if set, online when logged in, else offline
group: null  # null: the sweep directory name inside a multirun
video_every: 0  # an evaluation video every K iterations (0: never)
video_steps: 300
video_width: 320
video_height: 240
skill_videos: false  # with trainer.skills_every: at each round of skill trials, one MP4 per skill (the first failed trial, else trial 0; the reference beside it) in <run_dir>/videos/ and on W&B as video/<skill>

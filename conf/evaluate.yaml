# `python -m platform.evaluate runs='[RUN_DIR,...]' out=DIR`: the evaluation report (evals/README.md).
defaults:
  - predictability: default
  - _self_

runs: []  # training run folders (hydra.run.dir of platform.train); empty: predictability only
sweep: []  # Hydra multirun folders (python -m platform.train -m ...), one or a list: all their runs are added
out: reports/latest
which: last  # checkpoint of each run
scenarios: [stand_trot_pace, locomotion_turns, kick, jump]  # conf/scenario/<name>.yaml
scenario_dir: null  # folder of scenario files; null: conf/scenario
num_envs: 16  # parallel episodes per (policy, scenario, seed)
seeds: [0, 1]  # evaluation seeds
randomization_preset: paper  # conf/randomization preset for evaluation (paper | none); null keeps each run's own
library: null  # a motion library folder; null: the first run's (or the default) library
cache_dir: .cache/predictability  # fitted predictability models, keyed by their inputs
scenario_seed: 0  # state machine seed of the scenario references
fig7_scenario: stand_trot_pace
fig5_scenario: stand_trot_pace
fig9_scenario: kick
fig9_horizons: [2, 16]  # "short" and "long" (the nearest horizons evaluated)
wandb: false  # log the tables and images to W&B (offline unless logged in)
wandb_project: go1-motor-skills
progress: true
skills:  # skill success criteria (evals/skills.py): `python -m platform.bench skills`, the report's skill table
  kick_pitch_deg: 35.0  # the trunk's nose-up pitch must reach this (deg) ...
  kick_foot_height_m: 0.45  # ... and the kicking foot's lowest point this height (m), with no fall
  jump_forward_m: 0.40  # forward trunk displacement from take-off stand to landing stand (m), with no fall
  required_rate: 0.9  # a skill passes with at least this fraction of successful trials (90 of 100)
  scenarios: {kick: kick, jump: jump}  # conf/scenario/<name>.yaml each skill is measured on

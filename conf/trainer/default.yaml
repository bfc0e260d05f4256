# The training loop's budget and bookkeeping (platform/learning/trainer.py).
total_frames: 20000000  # env frames (B x policy steps)
max_minutes: null  # wall-time budget; training stops at whichever comes first
rollout_steps: 24  # T: policy steps per env per iteration
checkpoint_every: 50  # iterations; every env restarts from a seeded full reset after each
keep_checkpoints: 3
eval_every: 50  # iterations between evaluation episodes (0: never)
eval_envs: 16
eval_steps: 500
torch_threads: 1  # torch intra-op threads while collecting; 1 is 10-40x faster than 2 on a busy 2-core machine (0: env.threads)
update_threads: 1  # torch threads during the PPO update (0: env.threads); 2 only pays on an otherwise idle machine (README)
progress_bar: true
auto_resume: true  # a run dir that already holds checkpoints is resumed, not overwritten (SLURM requeue)
ema_decay: 0.0  # > 0 (e.g. 0.99): an exponential moving average of the policy's weights per iteration, in every checkpoint (model_ema)
overlap: true  # true: the PPO update of batch k on a second thread while batch k + 1 is collected (one update of policy lag; README "Overlap")
update_nice: 19  # with overlap: the update thread's nice value (19: it takes the cores the collection leaves idle and yields to MuJoCo's threads; 0: equal priority)
skill_weights: {}  # {locomotion: w, kick: w, jump: w}; empty: equal shares
failure_sampling: 0.0  # > 0 (e.g. 2): each clip's weight x (1 + this x its recent early-termination rate): more episodes for the clips the policy falls on (README "Failure sampling")
failure_sampling_decay: 0.9  # moving average of each clip's termination rate over iterations (weight on the past)
skill_lead_in_s: 0.0  # > 0 (e.g. 2): each skill clip (kick, jump) played by the state machine after 0 .. this many seconds of stand, the way bench skills evaluates it (README "Lead-in")
base_drift_from: 0.0  # in [0, 1]: task.termination.max_base_drift applies from this training progress on (0: throughout)
swa_start: null  # in [0, 1) (e.g. 0.5): from this training progress on, also the uniform average of the weights (of model_ema where kept), in every checkpoint (model_swa), which evaluation then loads; null: none (README "Tail average")
skills_every: 0  # > 0: every this many iterations, trainer.skills_trials kick and jump trials from stand, as python -m platform.bench skills runs them (randomization paper, the skills the run trains), logged as skills/<skill>_success_rate, _fall_rate and the measures' medians (skills/jump_forward_m_median, ...); 0: never
skills_trials: 32
learning_curve: true  # when the run ends, <run_dir>/learning_curve.png (platform/learning/curves.py; python -m platform.evaluate curve RUN draws it any time)
eval_weights: auto  # the weights eval_every's episodes and the videos run: auto (what load_run and the bench commands load: the tail average once it holds an update, else model_ema where kept, else the live weights) | live | ema | swa (before the tail average starts: as auto); logged per evaluation as eval/weights
max_skipped_iterations: 5  # iterations in a row whose every PPO gradient step is skipped (a non-finite loss or gradient: a diverged run) before training stops with an error instead of spending its budget

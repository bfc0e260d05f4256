# Motion sources of the embedded default (no data): procedural gaits, the high-kick sketch and
# the optimized forward jump. `motion=mocap motion.mocap_dir=PATH` swaps in captured locomotion.
name: default
fps: 100  # Hz, clip rate: one frame per policy step (0.01 s)
mocap_dir: null
# where `ensure_default_library` builds and caches the library (a hash of these inputs names it)
cache_dir: .cache/motion
library: null  # a built library folder to use as is (training/evaluation read it instead of building)
built_library: null  # set by the trainer: the cached library a run started on (its config.yaml; resume and evaluation read the same clips)
demo: false  # train on envs.demo_clips instead of the library (platform/learning/sampler.py)

gaits:
  trunk_height_m: 0.28
  stance_width_m: 0.0  # extra lateral foot offset outside the thigh joint (m)
  stance_forward_m: 0.0  # forward foot offset from the hip (m)
  sway: lipm  # lipm: the trunk sways sideways over the supporting feet (linear inverted pendulum; a pace sways ~3 cm) | none (platform/motion/gaits.py)
  lift_fraction: 0.1  # share of a swing at each end that only lifts / sets down (no slip near the ground)
  blend_s: 1.0  # transitions blend every command over this long (smoothstep)
  loop_cycles: 2  # gait cycles in a looping state clip
  stand_loop_s: 1.0  # length of the (static) stand clip
  # contact patterns: phase offset per leg FR FL RR RL (cycles), stance fraction of a cycle
  patterns:
    trot: {offsets: [0.0, 0.5, 0.5, 0.0], duty: 0.5}  # diagonal pairs in sync
    pace: {offsets: [0.0, 0.5, 0.0, 0.5], duty: 0.6}  # lateral pairs in sync
  # paper 5.2: trot for quick starts (out of stand) and higher speed, pace at low speed.
  # step_hz must give a whole number of frames per cycle at fps (100 / step_hz integer).
  speeds:
    stand: {forward_mps: 0.0, yaw_rate_radps: 0.6, gait: trot, step_hz: 2.0, step_height_m: 0.06}
    slow: {forward_mps: 0.4, yaw_rate_radps: 0.5, gait: pace, step_hz: 2.0, step_height_m: 0.07}
    fast: {forward_mps: 1.0, yaw_rate_radps: 0.6, gait: trot, step_hz: 2.5, step_height_m: 0.08}

# the high-kick sketch (paper 5.3): platform/motion/kick.py
kick:
  leg: FR  # FR or FL
  pitch_deg: 40.0  # trunk pitch, nose up
  foot_height_m: 0.50  # kicking foot's sphere bottom above the ground at the top
  foot_forward_m: 0.15  # kicking foot ahead of its hip (world x) at the top
  trunk_height_m: 0.26  # trunk height at the top (front support leg must still reach the ground)
  trunk_back_m: 0.03  # trunk shifts back over the hind legs
  stand_s: 0.5
  rise_s: 1.0
  hold_s: 0.5
  return_s: 1.0

# the forward jump by trajectory optimization (paper 5.3): platform/motion/jump.py
jump:
  distance_m: 0.45
  stance_s: 0.35  # push-off, four feet on the stand footholds
  flight_s: 0.25  # no contact
  landing_s: 0.45  # four feet on the footholds moved distance_m forward
  rest_s: 0.3  # still stand before and after
  mass_kg: 12.7434  # Go1 total (go1.md)
  mu: 0.3  # linearized friction pyramid: below the lowest ground friction of randomization=paper (0.4; the floor sets a contact's friction). At 0.6 the push-off slips on grounds below ~0.45 (platform/learning/README.md)
  max_force_n: 250.0  # per foot, normal
  reach_box_m: [0.12, 0.06]  # foot within +-x, +-y of its stand placement (trunk frame)
  reach_z_m: [-0.34, -0.16]  # ground point below the trunk origin (trunk frame): leg length range
  min_height_m: 0.15
  tuck_m: 0.06  # feet pulled up in flight (trunk frame)
  effort_weight: 1.0e-4
  smooth_weight: 1.0e-3
  rate_weight: 1.0
  max_iter: 1000
  cache_dir: null  # default: <cache_dir>/jump

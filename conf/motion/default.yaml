# Motion sources of the embedded default (no data): procedural gaits, the high-kick sketch and
# the optimized forward jump. `motion=mocap motion.mocap_dir=PATH` swaps in captured locomotion.
name: default
fps: 100  # clip rate (DESIGN.md)
mocap_dir: null
# where `ensure_default_library` builds and caches the library (a hash of these inputs names it)
cache_dir: .cache/motion

gaits:
  trunk_height_m: 0.28
  stance_width_m: 0.0  # extra lateral foot offset outside the thigh joint (m)
  stance_forward_m: 0.0  # forward foot offset from the hip (m)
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

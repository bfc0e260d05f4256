# Dog keypoints -> Go1 clips (platform/motion/retarget.py) and clip segmentation into the nine
# locomotion states (platform/motion/segmentation.py). How each number was chosen:
# platform/motion/README.md, sections "Retargeting" and "Segmentation".
retarget:
  axes: unity_left_handed  # capture axes (platform/motion/mocap.py AXES)
  capture_fps: 60.0
  fps: 100.0  # Hz, output clip rate: one frame per policy step (0.01 s)
  # capture joint ids per Go1 leg, in leg order FR, FL, RR, RL (6/10/16/19 lie on the dog's right)
  shoulder_ids: [6, 11, 16, 20]
  toe_ids: [10, 15, 19, 23]
  # animal -> robot scale: Go1 nominal hip height 0.288 m (thigh-to-foot 0.2648 + foot radius
  # 0.023) over the dog's median shoulder/hip height above ground in walking, 0.36 m
  scale: 0.8
  # the dog's median skeleton (walking frames of the captures): shoulder-to-hip length and the
  # lateral distance between the left and right shoulder keypoints
  animal_shoulder_hip_length_m: 0.43
  animal_shoulder_width_m: 0.085
  smoothing_sigma_s: 0.01  # Gaussian smoothing of the keypoints before fitting (0: off)
  ground_percentile: 15.0  # per toe: the contact level is this percentile of its height
  # foot-height thresholding (Kang et al. 2021), robot scale: a toe lower than the threshold
  # and slower than stance_speed_mps is in stance: height 0, held still; phases shorter than
  # min_phase_s are merged away; off stance the foot rises smoothly (C1) back to the captured
  # height within foot_rise_s, and leaves its held position only once it is above the contact
  # height (0.01 m, clip.py), fully foot_free_band_m above it
  foot_height_threshold_m: 0.02
  stance_speed_mps: 0.4
  min_phase_s: 0.03
  foot_rise_s: 0.05
  foot_free_band_m: 0.02
  swing_clearance_m: 0.03  # a swinging foot is at least this high once it has risen
  # a held stance foot stays within this distance of its captured position (m): above the largest
  # stance drift of the seven captures (0.109 m, dog_walk09), so they are held as before; a foot the
  # capture drags farther (a dog turning on the spot) is pulled along at this distance
  stance_hold_radius_m: 0.12
  # input checks, before any fitting: every keypoint coordinate within this distance of the origin
  # (m; the captures stay within 11 m) and no keypoint faster than this between two frames (m/s; the
  # captures' fastest is 10.8 m/s, a galloping dog's body about 15)
  max_abs_coordinate_m: 100.0
  max_keypoint_speed_mps: 30.0
  # the clip's own bars: `retarget` exits non-zero when a figure misses one (--force writes it anyway)
  max_foot_rmse_m: 0.01
  max_unreachable_fraction: 0.02
  max_joint_limit_violation_rad: 0.0
  min_foot_height_m: -0.001  # the lowest foot-sphere bottom (m): on or above the ground within 1 mm

segmentation:
  stand_speed_mps: 0.12  # |forward speed| below: stand
  fast_speed_mps: 0.95  # forward speed above: fast (between: slow); the dog paces at 0.9, trots at 1-1.5
  turn_rate_radps: 0.3  # |yaw rate| above: left (positive) or right (negative)
  hysteresis: 0.1  # a label switches once past a threshold by this fraction of it
  smoothing_s: 0.3  # Gaussian smoothing of speed and yaw rate before labelling
  min_segment_s: 0.6  # shorter runs of one label are merged into their neighbours
  max_pitch_deg: 25.0  # frames with more trunk pitch/roll (sitting, rearing) are "other"
  min_height_m: 0.2  # ... and frames with a lower trunk
  loop_min_s: 0.6  # a looping state clip lasts at least this long
  loop_max_s: 2.0  # ... and at most this long
  transition_pad_s: 0.5  # a transition clip spans 0.2 s to 2x this before the label change, this after

# Locomotion from real dog motion capture: `motion=mocap motion.mocap_dir=PATH`.
# The states and transitions the capture contains come from it (retargeting + segmentation with
# the settings of motion/retarget.yaml); those it lacks, and the kick and jump, from the default
# generators below.
defaults:
  - default
  - retarget
  - _self_

name: mocap
mocap_dir: ???  # folder of *_joint_pos.txt captures (../shared/mocap/README.md format)

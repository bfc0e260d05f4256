"""Motion generation: clips, retargeting, sketches, trajectory optimization, the state machine."""

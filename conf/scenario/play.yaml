# The controller's default script (python -m platform.play and make play): a trot, a turn, a kick and a jump from one
# start, as a user would drive it; evaluated with platform.evaluate it gives the same figures as the controller.
name: play
description: "stand, trot (fast), a left turn at speed, stand, kick, jump: the controller's default script"
commands: "stand:2,fast:4,fast-left:3,stand:1,kick,jump"
study: false
skill: locomotion  # the script's tracking errors; kick and jump are scored on their own scenarios

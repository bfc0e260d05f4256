# Locomotion with gait and speed changes and turns in both directions.
name: locomotion_turns
description: "speed changes, gait transitions and left/right turns"
commands: "stand:1,slow:2,slow-left:2,fast-left:2,fast:2,fast-right:2,slow-right:2,stand-left:2,stand:2"
study: true
skill: locomotion

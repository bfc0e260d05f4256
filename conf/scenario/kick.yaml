# The high kick from the sketch (section 5.3), from stand and back; the Fig. 9 scenario.
name: kick
description: "high kick from stand (sketch source)"
commands: "stand:1,kick,stand:1"
study: false
skill: kick  # evaluated only on policies trained on this skill

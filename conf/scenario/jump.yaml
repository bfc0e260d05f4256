# The forward jump from trajectory optimization (section 5.3), from stand and back: the library's jump clip (0.45 m by default; exp/multi_skill asks 0.50 m).
name: jump
description: "forward jump from stand (trajectory optimization source)"
commands: "stand:1,jump,stand:1"
study: false
skill: jump  # evaluated only on policies trained on this skill

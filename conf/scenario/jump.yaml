# The 0.45 m forward jump from trajectory optimization (section 5.3), from stand and back.
name: jump
description: "forward jump from stand (trajectory optimization source)"
commands: "stand:1,jump,stand:1"
study: false
skill: jump  # evaluated only on policies trained on this skill

# The paper's Fig. 5 / Fig. 7 script: stand, a quick start into trot (fast), then pace (slow).
# The first transition comes at about 5 s, the second at about 10 s, as in Fig. 7a.
name: stand_trot_pace
description: "stand, trot (fast), pace (slow): the paper's Fig. 5 and Fig. 7 script"
commands: "stand:5,fast:5,slow:6"
study: true  # counts in the horizon study's bins (a locomotion scenario)
skill: locomotion

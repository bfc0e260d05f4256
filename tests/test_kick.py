"""The high-kick sketch: 40 deg pitch, 0.50 m foot height, from and back to stand."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from platform.motion import gaits, kick
from platform.motion.clip import derive
from platform.motion.library import DEFAULT_CONFIG

CFG = OmegaConf.load(DEFAULT_CONFIG)
SETTINGS = gaits.gait_settings(CFG.gaits)


@pytest.mark.parametrize("leg", ["FR", "FL"])
def test_kick_reaches_pitch_and_height(leg: str) -> None:
    clip = kick.sketch_kick(OmegaConf.merge(CFG.kick, {"leg": leg}), SETTINGS)
    m = kick.kick_metrics(clip, leg)
    assert m["max_pitch_deg"] == pytest.approx(40.0, abs=1.0)  # nose up
    assert m["kick_foot_max_height_m"] == pytest.approx(0.50, abs=0.01)
    assert clip.skill == "kick" and clip.source == "sketch" and not clip.loop
    # nose up: at the top the front hips are higher than the hind hips by 2 * 0.1881 * sin(40 deg) = 0.242 m,
    # and gravity in the trunk frame points backward: r_g x = -sin(40 deg) = -0.643
    from platform.motion.rotations import quat_to_matrix

    top = int(np.argmax(kick.kick_weight(kick.KickConfig(), clip.fps)))
    hips_z = (quat_to_matrix(clip.base_quat[top]) @ np.array([[0.1881, 0, 0], [-0.1881, 0, 0]]).T)[2]
    assert hips_z[0] - hips_z[1] == pytest.approx(0.242, abs=1e-3)
    assert derive(clip).x_ref[top, 3] == pytest.approx(-0.643, abs=1e-3)

def test_kick_starts_and_ends_in_the_stand_pose() -> None:
    clip = kick.sketch_kick(CFG.kick, SETTINGS)
    stand, _ = gaits.state_clip("stand", SETTINGS)
    for frame in (0, -1):
        assert np.allclose(clip.joint_pos[frame], stand.joint_pos[0], atol=1e-9)
        assert np.allclose(clip.base_pos[frame], stand.base_pos[0], atol=1e-9)
    # support feet stay on the ground and do not slip while the kick foot rises
    f = derive(clip)
    support = [i for i in range(4) if i != 0]
    assert f.foot_contact[:, support].all()
    assert np.abs(np.diff(f.foot_pos[:, support, :2], axis=0)).max() < 1e-9
    # the kicking foot lifts before it moves: no horizontal motion while within 1 cm of the ground
    both = f.foot_contact[1:, 0] & f.foot_contact[:-1, 0]
    assert np.abs(np.diff(f.foot_pos[:, 0, :2], axis=0))[both].max() < 1e-9


def test_bad_kick_leg_names_the_key() -> None:
    with pytest.raises(kick.KickConfigError, match="kick.leg"):
        kick.sketch_kick(OmegaConf.merge(CFG.kick, {"leg": "RR"}), SETTINGS)
    with pytest.raises(kick.KickConfigError, match="out of the leg's reach"):
        kick.sketch_kick(OmegaConf.merge(CFG.kick, {"foot_height_m": 0.9}), SETTINGS)

"""The numpy oracle of BatchedPhysics.step's writes and flags (envs/physics.py, whose arithmetic around MuJoCo's
batch step is envs/kernels.py controls_kernel and divergence_kernel)."""

from __future__ import annotations

import numpy as np
from mujoco import batch

from envs.physics import _WARNING_NUMBER, BatchedPhysics


class NumpyPhysics(BatchedPhysics):
    """BatchedPhysics whose step writes the controls and the trunk wrench and flags divergence in numpy."""

    def step(self, q_des: np.ndarray, xfrc_trunk: np.ndarray | None = None) -> np.ndarray:
        """BatchedPhysics.step with the controls, the pushes' wrench and the divergence flags in numpy."""
        b = self._batch
        self._ctrl[:, self._act] = q_des
        if xfrc_trunk is not None:
            self._xfrc[:, self.index.trunk_body] = xfrc_trunk
            self._pushing = True
        elif self._pushing:
            self._xfrc[:, self.index.trunk_body] = 0.0
            self._pushing = False
        failed = np.zeros(self.num_envs, dtype=bool)
        try:
            b.step(None, self.substeps, self._stage)
        except batch.SimulationError as error:  # those envs kept their previous state
            failed[error.ids] = True
        warnings = b.warning[:, :, _WARNING_NUMBER].sum(axis=1)
        diverged = warnings > self._warnings_seen
        self._warnings_seen[:] = warnings
        diverged |= failed
        # NaN/inf anywhere in an env's state makes its sum non-finite (so does a sum past 1e308);
        # one total first: the per-env sums only when it is not finite (the same flags, fewer calls)
        if not np.isfinite(self._qpos.sum() + self._qvel.sum()):
            diverged |= ~np.isfinite(self._qpos.sum(axis=1) + self._qvel.sum(axis=1))
        return diverged

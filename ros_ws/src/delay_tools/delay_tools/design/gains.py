"""The gains file of the law ``joint_feedforward`` (Sec. VI arm), written by every design of it."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ['write_joint_feedforward_gains']


def write_joint_feedforward_gains(path: str, *, K: np.ndarray, d: float, design: dict[str, Any],
                                  scalars: dict[str, float], solver: dict[str, Any],
                                  certificate: dict[str, Any], overwrite: bool) -> dict[str, Any]:
    """Write the ``joint_feedforward`` gains file (model arm2dof, matrix K (2, 4), delay d s).

    Returns:
        ``{'gains_file': path, 'sha256': digest}`` of the written file.

    Raises:
        delay_controller.errors.GainsFileError: the file cannot be written (e.g. exists).
    """
    from delay_controller.gains import write_gains
    from delay_plant.arm2dof import JOINT_NAMES
    gf = write_gains(path, law='joint_feedforward', model='arm2dof', joint_names=JOINT_NAMES,
                     delay=d, measurement_delay=d, design=design, matrices={'K': K},
                     scalars=scalars, solver=solver, certificate=certificate, overwrite=overwrite)
    return {'gains_file': str(gf.path), 'sha256': gf.sha256}

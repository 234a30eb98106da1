"""The gains file of the law ``joint_feedforward`` (Sec. VI arm), written by every design of it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from delay_tools.lmi.jensen import JensenResult

__all__ = ['write_jensen_gains', 'write_joint_feedforward_gains']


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


def write_jensen_gains(path: str, res: JensenResult, samples: int, checks: dict[str, Any], *,
                       solver: str, overwrite: bool) -> dict[str, Any]:
    """The gains file of law joint_feedforward for a feasible Jensen solve ``res``.

    ``checks`` is :func:`jensen_checks` of ``res``; returns ``{'gains_file', 'sha256'}``.
    """
    if res.K is None:
        raise ValueError('write_jensen_gains needs a feasible solve (its K is None)')
    vertices, dense = checks['certificate'], checks['certificate_dense']
    return write_joint_feedforward_gains(
        path, K=res.K, d=res.d,
        design={'formulation': 'jensen', 'samples': samples, 'reference': 'bahrami',
                'law_state': 'e = [q~; qd~]'},
        scalars={'margin': float(res.margin or 0.0),
                 'lmi_dense_phi_max': dense['phi_max'],
                 'eps_descriptor': float(res.eps_descriptor or 0.0),
                 'frozen_abscissa_dense': checks['frozen_abscissa_dense']},
        solver={'name': solver, 'status': res.status, 'seconds': res.seconds},
        certificate={'lmi_vertices_phi_max': vertices['phi_max'],
                     'minus_Pb_lambda_min': -vertices['Pb_min'],
                     'ok': bool(vertices['ok'])},
        overwrite=overwrite)

"""The control laws, one per module, all behind :class:`~delay_controller.laws.base.ControlLaw`.

=====================  ===========================================================  ============
module                 law (paper, equation)                                        model
=====================  ===========================================================  ============
``computed_torque``    inverse-dynamics PD, "standard controller" (Bahrami, Namvar)  arm2dof
``lmi_nonminimal``     law (7)-(8) on the non-minimal model (Bahrami, Namvar)       arm2dof
``joint_feedforward``  law (7)-(8) in joint coordinates (Bahrami, Namvar)           arm2dof
``predictor``          computed torque on the model-predicted state (no paper)      arm2dof
``delay_based``        delay-based law, eqs. (11)-(12) (Gomez et al.)               motor_joints
``pd``                 PD comparison law, eqs. (11), (13) (Gomez et al.)            motor_joints
=====================  ===========================================================  ============

Each module has the law class and ``build(model, params)``; :mod:`delay_controller.registry`
lists them with their parameters. ``base`` holds what they share, including the one tracking-error
sign convention e = q - q_r.
"""

"""The launcher: ``launcher`` (processes, :func:`launch`), ``parameters`` (every node's ROS
parameters from a scenario, the params file), ``domains`` (ROS domain id reservation).

Imports only ``loop``, ``bags``, ``errors``, ``delay_plant`` and ``delay_controller``.
"""

"""Run the four nodes of the loop in this process (real rclpy, real DDS) for the graph tests."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from delay_controller.controller_node import ControllerNode
from delay_plant.plant_node import PlantNode
from delay_tools.launch.parameters import node_parameters, scenario_manifest
from delay_tools.loop.scenario import Scenario
from delay_tools.recorder_node import BatchTake, RecorderNode, spin_taking
from delay_tools.relay_node import RelayNode

NODE_CLASSES = {'plant': PlantNode, 'relay': RelayNode, 'controller': ControllerNode,
                'recorder': RecorderNode}


def overrides(values: dict[str, Any]) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def spin_until(executor: Executor, future: Any, timeout: float,
               batch: BatchTake | None = None) -> None:
    """Spin until ``future``; ``batch``: the recorder's batch take every its period too."""
    spin_taking(executor, future.done, timeout, batch)


def run_graph(context: Any, scenario: Scenario, bag: Path, *,
              node_classes: dict[str, type] | None = None,
              separate: tuple[str, ...] = (),
              timeout: float = 120.0, batch_recorder: bool = False) -> dict[str, Any]:
    """Build plant, relay, controller, recorder from the launcher's parameters and run them.

    ``node_classes`` replaces node classes (e.g. a slowed-down controller); ``separate`` names
    nodes spun by their own SingleThreadedExecutor in a background thread (so deliveries to them
    interleave differently from run to run); ``batch_recorder``: the recorder is in no executor
    and takes in batches (:class:`BatchTake`, with message info) between the others' callbacks,
    as the bench's in-process case does. Returns the nodes.
    """
    classes = {**NODE_CLASSES, **(node_classes or {})}
    params = node_parameters(scenario, bag, manifest=scenario_manifest(scenario))
    # the EventsExecutor cannot deliver message info; the batch take can
    params['recorder']['message_info'] = batch_recorder
    nodes = {}
    for name, values in params.items():
        if name == 'command_relay':
            nodes[name] = RelayNode(node_name='command_relay', context=context,
                                    parameter_overrides=overrides(values))
        else:
            nodes[name] = classes[name](context=context, parameter_overrides=overrides(values))
    executor = EventsExecutor(context=context)
    side = SingleThreadedExecutor(context=context)
    batch = BatchTake(nodes['recorder']) if batch_recorder else None
    for name, node in nodes.items():
        if name != 'recorder' or batch is None:
            (side if name in separate else executor).add_node(node)
    thread = threading.Thread(target=side.spin, daemon=True) if separate else None
    if thread is not None:
        thread.start()
    try:
        spin_until(executor, nodes['plant'].finished, timeout, batch)
        spin_until(executor, nodes['recorder'].finished, 30.0, batch)
        nodes['recorder'].verify()
    finally:
        nodes['recorder'].close()
        executor.shutdown()
        if batch is not None:
            batch.shutdown()
        side.shutdown()
        if thread is not None:
            thread.join(5.0)
        for node in nodes.values():
            node.destroy_node()
    return nodes


def record_run(scenario: Scenario, bag: Path) -> Path:
    """One successful graph run in a fresh rclpy Context (for module-scoped bag fixtures)."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        nodes = run_graph(context, scenario, bag)
        assert nodes['plant'].finished.result() is True, nodes['plant'].error
        assert nodes['recorder'].check['ok'], nodes['recorder'].check
    finally:
        rclpy.try_shutdown(context=context)
    return bag

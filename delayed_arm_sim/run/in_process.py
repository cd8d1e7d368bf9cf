"""The run with every node in this process, on one executor, over real DDS.

The loop's messages go over DDS; the recorder of this process is handed what
the loop nodes publish (``Recorder(intra_process=True)``, like a rosbag2
recorder composed into the nodes' process with intra-process
communication), so recording takes no delivery off the loop's thread, and
the publishers wait for no recorder reader (``expected_recorders`` 0).
"""

from __future__ import annotations


import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from adaptive_nn_controller.controller_node import ControllerNode
from delayed_arm_sim.core.params import transport_delay_configs
from delayed_arm_sim.core.timebase import NS_PER_S
from delayed_arm_sim.ros.isolation import scoped_environ
from delayed_arm_sim.run.loop import (
    INTERRUPTED,
    LoopOutcome,
    RunError,
    node_cli_args,
    recorded_topics,
)
from delayed_arm_sim.run.progress import Progress
from delayed_arm_sim.nodes.delay_node import DelayNode
from delayed_arm_sim.nodes.plant_node import PlantNode
from delayed_arm_sim.nodes.recorder_node import Recorder
from delayed_arm_sim.ros.executor import make_executor, spin_until
from reference_gen.reference_node import ReferenceNode


def run_in_process(tree, out, params_path, env, progress, stop, view=None) -> LoopOutcome:
    context = Context()
    # signals are StopRequest's: rclpy's handler would raise KeyboardInterrupt
    # anywhere (into the MCAP writer) or, for a private context, kill the process
    with scoped_environ(env):            # the discovery range rcl reads at init
        rclpy.init(args=["--ros-args", "--params-file", str(params_path)], context=context,
                   domain_id=int(env["ROS_DOMAIN_ID"]),
                   signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    relays = transport_delay_configs(tree)
    bar = Progress(progress, tree["plant"]["duration"])
    try:
        try:
            recorder = Recorder(output=str(out), config_text=params_path.read_text(),
                                topics=recorded_topics(relays), context=context,
                                tap=view.tap if view else None, intra_process=True)
        except ValueError as exc:
            raise RunError(str(exc)) from None
        nodes.append(recorder)
        loop = {"context": context, "record": recorder.callback_for,
                "parameter_overrides": [Parameter("expected_recorders", value=0)]}
        controller = ControllerNode(cli_args=node_cli_args(relays, "controller"), **loop)
        nodes += [controller, ReferenceNode(**loop)]
        nodes += [DelayNode(name, **loop) for name in relays]
        plant = PlantNode(cli_args=node_cli_args(relays, "plant"), **loop)
        nodes.append(plant)
        executor = make_executor(nodes, context=context)
        period_s = plant.config.control_period_ns / NS_PER_S

        def finished():
            bar.update(plant.sim.k * period_s)
            return plant.done or recorder.done or bool(stop)

        try:
            # the recorder is handed each message as it is published: once the
            # plant has finished it holds all the loop sent, nothing to drain
            spin_until(executor, finished)
        except ExternalShutdownException:
            pass
        finally:
            recorder.close()
            executor.shutdown()
        steps = plant.sim.k
        if stop:
            return LoopOutcome(130, INTERRUPTED, steps)
        if recorder.failure:
            return LoopOutcome(1, recorder.failure, steps)
        # the plant sees a non-finite command; the controller knows whose it is
        error = controller.nonfinite if plant.exit_code else None
        return LoopOutcome(plant.exit_code or 0, error or plant.error, steps)
    finally:
        bar.close()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)

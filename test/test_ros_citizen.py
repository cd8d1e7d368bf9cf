"""The graph as ROS users drive it (issue 12): sim time, parameter descriptors,
run-time set_parameters, ``-p`` over ``--params-file``, mixed lists.

The executables run from the source tree (``python -m``), each in this test
process's private domain; the services are called through rclpy clients, as
``ros2 param`` calls them.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, SetParameters
from sensor_msgs.msg import JointState

from adaptive_nn_controller.controller_node import ControllerNode
from delayed_arm_sim.core.params import load_parameter_file
from delayed_arm_sim.run.command import RunOptions, run
from delayed_arm_sim.nodes.plant_node import PlantNode
from delayed_arm_sim.interface.topics import EFFORT_COMMAND, JOINT_STATES, REFERENCE
from delayed_arm_sim.ros.parameters import ros_arguments

from test_controller_node import joint_state, reference

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "config" / "paper.yaml"
MODULES = {
    "plant": "delayed_arm_sim.nodes.plant_node",
    "reference": "reference_gen.reference_node",
    "controller": "adaptive_nn_controller.controller_node",
}


def _env():
    env = dict(os.environ)  # ROS_DOMAIN_ID and LOCALHOST from conftest
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


def _start(name, *ros_args):
    return subprocess.Popen(
        [sys.executable, "-m", MODULES[name], "--ros-args", *ros_args],
        cwd=REPO,
        env=_env(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.communicate()[0]


def _until_exit(h, proc, seconds=60):
    """Spin ``h`` while ``proc`` runs (at most ``seconds``), stop it; its output."""
    try:
        deadline = time.monotonic() + seconds
        while proc.poll() is None and time.monotonic() < deadline:
            h.executor.spin_once(timeout_sec=0.05)
    finally:
        out = _stop(proc)
    return out


# ------------------------------------------------------------------ 1: sim time


@pytest.mark.processes
@pytest.mark.parametrize(
    "sim_time",
    [("plant", "reference", "controller"), ("reference", "controller")],
    ids=["all", "reference+controller"],
)
def test_the_three_executables_finish_a_run_on_sim_time(sim_time):
    procs = {}
    try:
        for name in ("controller", "reference", "plant"):
            extra = ["-p", "use_sim_time:=true"] if name in sim_time else []
            procs[name] = _start(
                name,
                "--params-file",
                str(PAPER),
                *extra,
                "-p",
                "duration:=0.2",
                "-p",
                "command_timeout_limit:=20.0",
            )
        try:
            code = procs["plant"].wait(90)
        except subprocess.TimeoutExpired:
            code = None
    finally:
        out = {name: _stop(proc) for name, proc in procs.items()}
    assert code == 0, out["plant"]
    assert "finished: 1000 steps" in out["plant"], out["plant"]
    assert procs["controller"].returncode == 0, out["controller"]
    assert procs["reference"].returncode == 0, out["reference"]


@pytest.mark.ros
def test_delayed_arm_run_accepts_use_sim_time(tmp_path):
    config = tmp_path / "sim.yaml"
    config.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n")
    assert load_parameter_file(config)["/**"]["use_sim_time"] is True
    code = run(
        RunOptions(config=config, duration=0.05, out=tmp_path / "run", progress=False, report=False)
    )
    assert code == 0
    assert (tmp_path / "run" / "metadata.yaml").exists()


# ------------------------------------------------------------------ 2: descriptors


def _call(h, srv_type, service, request):
    client = h.probe.create_client(srv_type, service)
    h.spin_until(client.service_is_ready, f"service {service}")
    future = client.call_async(request)
    h.spin_until(future.done, f"answer of {service}")
    return future.result()


def _value(value) -> ParameterValue:
    v = ParameterValue()
    if isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, list):
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, value
    elif isinstance(value, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
    else:
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
    return v


def _set(h, node, **values):
    request = SetParameters.Request()
    request.parameters = [ParameterMsg(name=k, value=_value(v)) for k, v in values.items()]
    return _call(h, SetParameters, f"/{node}/set_parameters", request).results


@pytest.mark.ros
def test_describe_parameters_gives_each_its_own_name_description_range(h):
    h.make(PlantNode)
    names = ["command_timeout_limit", "substeps", "link_mass", "control_period", "delay.max"]
    request = DescribeParameters.Request()
    request.names = names
    described = _call(h, DescribeParameters, "/plant/describe_parameters", request).descriptors
    by_name = {d.name: d for d in described}
    assert [d.name for d in described] == names
    assert all(d.description for d in described)
    assert "kg" in by_name["link_mass"].description
    assert all(d.read_only for d in described)  # the plant has no live one
    substeps = by_name["substeps"].integer_range[0]
    assert (substeps.from_value, substeps.to_value) == (1, 1000)  # the documented bounds
    period = by_name["control_period"].floating_point_range[0]
    assert (period.from_value, period.to_value) == (0.0, 1.0)


@pytest.mark.ros
def test_set_parameters_refuses_read_only_and_bad_values_with_a_reason(h):
    plant = h.make(PlantNode)
    results = _set(h, "plant", substeps=-5)
    assert not results[0].successful and "substeps" in results[0].reason
    results = _set(h, "plant", duration="banana")
    assert not results[0].successful and "duration" in results[0].reason
    assert plant.get_parameter("substeps").value == 1
    assert plant.get_parameter("duration").value == 0.0

    ctrl = h.make(ControllerNode)
    gains = ctrl.law.params.copy()
    for bad in ({"k1": "banana"}, {"rho": 0.0}, {"k3": [1.0, 2.0, 3.0]}, {"nn.nodes": 5}):
        result = _set(h, "controller", **bad)[0]
        assert not result.successful, bad
        assert next(iter(bad)) in result.reason, (bad, result.reason)
    assert ctrl.config.k3 == (37.0, 37.0) and (ctrl.law.params == gains).all()


@pytest.mark.ros
def test_a_live_gain_takes_effect_in_the_law(h):
    """u_1 = −(k3 + 1/(2η_1) + 1/(4ϱ)) z̃2_1 on the first sample (Ŵ = 0, r = 0,
    s2 = 0): with q̇ = (1, 0) and z1 = 0, z̃2 = (1, 0) and u_1 = −99.5 for the
    paper's gains, −72.5 once k3 = [10, 10]."""
    ctrl = h.make(ControllerNode)
    result = _set(h, "controller", k3=[10.0, 10.0])[0]
    assert result.successful, result.reason
    assert ctrl.config.k3 == (10.0, 10.0)
    assert list(ctrl.get_parameter("k3").value) == [10.0, 10.0]
    efforts = h.subscribe(JointState, EFFORT_COMMAND)
    ref_pub = h.publisher(type(reference(0, [])), REFERENCE)
    state_pub = h.publisher(JointState, JOINT_STATES)
    h.wait_matched(ref_pub)
    h.wait_matched(state_pub)
    ref_pub.publish(reference(0, [((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))]))
    h.spin_until(lambda: 0 in ctrl.reference, "the reference sample")
    state_pub.publish(joint_state(0, (0.0, 0.0), (1.0, 0.0)))
    h.spin_until(lambda: efforts, "/effort_command")
    assert list(efforts[0].effort) == pytest.approx([-72.5, 0.0], abs=1e-12)


# ------------------------------------------------------------------ 3: -p wins


@pytest.mark.ros
@pytest.mark.processes
def test_a_p_after_the_params_file_wins(h):
    h.subscribe(JointState, JOINT_STATES)  # the reader the plant's start gate waits for
    proc = _start(
        "plant", "--params-file", str(PAPER), "-p", "duration:=0.01", "-p", "lockstep:=false"
    )
    out = _until_exit(h, proc)
    assert proc.returncode == 0, out
    assert "finished: 50 steps" in out, out


def test_command_line_overrides_take_the_last_and_this_nodes(tmp_path):
    (tmp_path / "x.yaml").write_text("plant:\n  ros__parameters:\n    duration: 5.0\n")
    argv = [
        "plant",
        "--ros-args",
        "--params-file",
        str(tmp_path / "x.yaml"),
        "-p",
        "duration:=1.0",
        "-p",
        "controller:k1:=[1.0, 2.0]",
        "--param",
        "duration:=2",
        "-p",
        "plant:substeps:=3",
    ]
    got = {p.name: p.value for p in ros_arguments(argv, "plant", str(tmp_path))[1]}
    assert got == {"duration": 2.0, "substeps": 3}


# ------------------------------------------------------------------ 4: mixed lists


@pytest.mark.ros
@pytest.mark.processes
def test_a_mixed_list_reads_as_floats_in_every_mode(tmp_path, h):
    config = tmp_path / "mixed.yaml"
    config.write_text("plant:\n  ros__parameters:\n    link_mass: [1, 0.7]\n")
    assert load_parameter_file(config)["plant"]["link_mass"] == [1.0, 0.7]
    assert all(isinstance(v, float) for v in load_parameter_file(config)["plant"]["link_mass"])
    # the in-process run hands the file to rcl (which refuses mixed lists)
    assert (
        run(
            RunOptions(
                config=config, duration=0.01, out=tmp_path / "run", progress=False, report=False
            )
        )
        == 0
    )
    # the executable, from a file and from -p
    h.subscribe(JointState, JOINT_STATES)  # the reader the plant's start gate waits for
    for args in (["--params-file", str(config)], ["-p", "link_mass:=[2, 0.5]"]):
        proc = _start("plant", *args, "-p", "duration:=0.002", "-p", "lockstep:=false")
        out = _until_exit(h, proc)
        assert proc.returncode == 0, out
        assert "Traceback" not in out

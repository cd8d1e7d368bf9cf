"""``delayed-arm bench`` prints one JSON object with every figure issue 4 asks for.

No timing is asserted (speed is for the benchmark to report, not for a test
to judge); the test checks that each figure is there, is measured (a positive
finite number) and is consistent with the others it is derived from.
"""

import json
import math
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(
    not (sys.prefix and (__import__("pathlib").Path(sys.prefix) / "lib" / "delayed_arm_sim"
                         / "plant").exists()),
    reason="needs the package installed in this interpreter's prefix (make install)")


def positive(x):
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


@pytest.mark.processes
def test_bench_quick_prints_every_figure():
    out = subprocess.run([sys.executable, "-m", "benchmarks.bench", "--quick",
                          "--duration", "0.2", "--memory", "0.4", "2"],
                         capture_output=True, text=True, timeout=300, check=True).stdout
    result = json.loads(out)                       # one JSON object, nothing else on stdout
    assert positive(result["pingpong_us"]["in_process"])
    assert positive(result["pingpong_us"]["cross_process"])
    for mode in ("in_process", "processes"):
        figures = result["lockstep"][mode]
        assert figures["steps"] == 1000            # 0.2 s at T_s = 0.2 ms
        assert positive(figures["real_time_factor"]) and positive(figures["us_per_step"])
    assert result["headless"]["steps"] == 1000 and positive(result["headless"]["real_time_factor"])
    assert result["headless_no_bag"]["steps"] == 1000
    assert positive(result["headless_no_bag"]["us_per_step"])
    paper = result["headless_no_bag_paper_20s"]
    assert paper["steps"] == 100_000 and positive(paper["real_time_factor"])
    # the example plug-in law over the paper's (None: examples/sliding_mode not installed)
    plugin = result["ratios"]["plugin_law_over_paper_no_bag"]
    assert plugin is None or positive(plugin)
    # cold (empty numba cache) and warm start of a node and of a short headless run
    for name in ("node_plant", "run_headless_no_bag"):
        start = result["start_s"][name]
        assert positive(start["cold"]) and positive(start["warm"])
    split = result["step_split_us"]
    assert positive(split["plant_core"]) and positive(split["controller_core"])
    # a whole in-process step holds its two cores and more (messaging, recording)
    assert positive(split["messaging_and_recording"])
    assert positive(result["step_over_pingpong"])
    ratios = result["lockstep_over_pingpong"]
    assert positive(ratios["in_process"]) and positive(ratios["processes"])
    assert ratios["targets"] == {"in_process": 2.5, "processes": 1.5}
    # the floors under the two ratios: the loop's messages with no work, in one
    # process; the three processes with no recorder, and a listener-only process
    floor = result["in_process_floor"]
    assert positive(floor["message_pattern_us_per_step"])
    assert positive(floor["message_pattern_over_pingpong"])
    floor = result["processes_floor"]
    assert positive(floor["unrecorded_us_per_step"])
    assert positive(floor["unrecorded_step_over_pingpong"])
    assert positive(floor["pingpong_with_listener_over_pingpong"])
    # the three targets against the minimal ping-pong, and the headless bag's
    floor = result["cross_process_floor"]
    for key in ("step_over_minimal", "package_over_minimal", "step_cpu_over_minimal_cpu"):
        assert positive(floor[key]["median"]), key
        assert floor[key]["range"][0] <= floor[key]["median"] <= floor[key]["range"][1]
    assert positive(floor["minimal_cpu_us"]["median"]) and positive(floor["step_cpu_us"]["median"])
    assert positive(result["headless_bag"]["bag_over_no_bag"]["median"])
    rss = result["peak_rss_mib"]
    assert positive(rss["0.4s"]) and positive(rss["2s"]) and positive(rss["ratio"])

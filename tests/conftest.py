import os
import sys
from pathlib import Path

# One BLAS thread (before numpy loads, here and in xdist workers, which inherit the
# environment): the suite's matrices are small, and extra OpenBLAS threads only spin when the
# workers share the cores (see the Makefile's test target)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hypothesis import HealthCheck, settings

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))
sys.path.insert(0, str(ROOT / "tests"))

# The same 40 examples per test on every run (derandomize: reproducible, and no example
# database to read and write); "thorough" draws 400 fresh ones.
settings.register_profile(
    "default",
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile("thorough", max_examples=400, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
collect_ignore = ["fixtures"]


def _build_each_app_once() -> None:
    """typer's CliRunner.invoke turns the Typer app into a click command on every call (37 ms
    of signature inspection for gsv's 13 commands, about 150 invocations in the suite). The app
    is the same object throughout a run, so its command is built once, on the first invocation
    (keyed by the app and its registered commands, so a changed app is built again). Every
    invocation still parses its arguments, runs the command and renders its output as
    `gsv ...` does; only typer's building of the command (what `gsv` does once at start) is
    shared. A typer without the private name keeps its own behaviour (only slower)."""
    import typer.testing

    build = getattr(typer.testing, "_get_command", None)
    if build is None:
        return
    built: dict[tuple[int, tuple[int, ...], tuple[int, ...]], tuple[object, object]] = {}

    def get_command(app):
        key = (id(app), tuple(map(id, app.registered_commands)),
               tuple(map(id, app.registered_groups)))
        if key not in built:
            built[key] = (app, build(app))  # the app kept alive: its id stays its own
        return built[key][1]

    typer.testing._get_command = get_command


_build_each_app_once()

# The slow tier: tests whose time goes into OS processes, servers, sockets, example scripts
# run as programs, seeded fault runs and Monte Carlo. `make test` runs them (nothing is
# dropped); `make test-fast` (-m "not slow") leaves them out for a quick loop while editing.
# Keys are node id prefixes; tests/test_tiers.py checks that each still names a test.
SLOW: dict[str, str] = {
    "tests/test_deploy_processes.py": "deployments as OS processes over Zenoh",
    "tests/test_deploy_zenoh.py": "Zenoh sessions",
    "tests/test_deploy_nats.py": "a nats-server process",
    "tests/test_zenoh_transport.py": "Zenoh sessions and processes",
    "tests/test_store.py::test_kill_9_keeps_every_commit": "a writer process killed",
    "tests/test_deploy.py::test_seeded_fault_runs_all_converge": "200 seeded fault runs",
    "tests/test_deploy.py::test_seeded_topology_fault_runs_converge": "seeded fault runs",
    "tests/test_deploy.py::test_without_heartbeats_fault_runs_fail": "seeded fault runs",
    "tests/test_deploy.py::test_without_catch_up_fault_runs_fail": "seeded fault runs",
    "tests/test_deploy.py::test_fuzzed_messages_never_crash": "a fuzz of the wire",
    "tests/test_wire.py::test_fuzz_mutated_messages_never_corrupt_a_proxy": "a fuzz",
    "tests/test_model.py::test_gsv_run_starts_a_models_deployments_over_zenoh": "processes",
    "tests/test_examples.py::test_example_scripts_run": "each example as a program",
    "tests/test_examples.py::test_rover_traverse_1000_waypoints": "a 1000-waypoint traverse",
    "tests/test_uncertainty.py::test_transform_chain_against_monte_carlo": "Monte Carlo",
    "tests/test_io_robot_malformed.py::test_malformed_bag": "a bag written per case",
    "tests/test_io_oem.py::test_interpolation_against_the_oem_package": "the oem package",
    "tests/test_io_rosbag.py::test_bag_equals_tf2": "tf2 through the system python",
    "tests/test_timelines.py::test_interpolation_equals_tf2_live": "tf2 through the system python",
}


def pytest_collection_modifyitems(config, items):
    import pytest

    for item in items:
        nodeid = item.nodeid.replace("\\", "/")
        if any(nodeid.startswith(k) for k in SLOW):
            item.add_marker(pytest.mark.slow)

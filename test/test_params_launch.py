"""The parameters file ``config/intent_node.yaml`` and the launch file ``launch/intent_node.launch.py``.

* The YAML holds every entry of NODE_PARAMETERS in order, at its default and type, each with a comment
  that gives its meaning, type, unit and range, so that the file cannot drift from params.py.
* A real ``intent_node --ros-args --params-file FILE`` process takes the file's values (read back over
  its parameter services) and refuses a bad value with one line.
* Both files are installed where ``get_package_share_directory`` looks, identical to the checkout's.
* The launch file is run against recording fakes of ``launch``/``launch_ros`` (neither is on PyPI, so
  CI has no real ones): the arguments it declares and the node it starts are checked on the calls.
"""

from __future__ import annotations

import re
import runpy
import subprocess
import sys
from collections.abc import Iterator
from importlib.metadata import distribution
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node, NodeNameNonExistentError
from rclpy.parameter import parameter_value_to_python
from test_node_process import START_TIMEOUT, assert_one_clear_line, script_command

from dualslip_ros.node.params import NODE_PARAMETERS, SPECS_BY_NAME, ParameterSpec
from dualslip_ros.tools.processes import child_env

from conftest import spin_until, test_domain

ROS_DOMAIN_ID = test_domain(46)
REPO = Path(__file__).resolve().parents[1]
PACKAGE = "dualslip_ros"
CONFIG = "config/intent_node.yaml"
LAUNCH = "launch/intent_node.launch.py"
INPUT_TOPICS = ("com", "grf/left", "grf/right")  # the node's subscriptions, relative to its namespace


# ------------------------------------------------------------------------------------------ the YAML file
def shipped_text() -> str:
    return (REPO / CONFIG).read_text(encoding="utf-8")


def shipped_values() -> dict[str, Any]:
    document = yaml.safe_load(shipped_text())
    assert list(document) == ["/**"], "one section for any node name and namespace"
    assert list(document["/**"]) == ["ros__parameters"]
    values: dict[str, Any] = document["/**"]["ros__parameters"]
    return values


def commented_entries(text: str) -> list[tuple[str, list[str]]]:
    """Each parameter line of ``text`` with the comment lines directly above it (without ``#``)."""
    entries: list[tuple[str, list[str]]] = []
    comments: list[str] = []
    for line in text.splitlines():
        if line.startswith("    #"):
            comments.append(line.strip()[1:].strip())
        elif match := re.match(r"^    ([a-z_]+):", line):
            entries.append((match.group(1), comments))
            comments = []
        else:
            comments = []
    return entries


def type_line(spec: ParameterSpec) -> str:
    """The last comment line of ``spec``'s entry: type, unit, range (:meth:`ParameterSpec.range_text`)."""
    if spec.is_float:
        unit = f"unit {spec.unit}" if spec.unit else "no unit"
        return f"type double, {unit}, range {spec.range_text()}"
    return "type bool" if isinstance(spec.default, bool) else "type string"


def test_yaml_has_every_parameter_in_order_at_its_default_and_type() -> None:
    values = shipped_values()
    assert list(values) == [spec.name for spec in NODE_PARAMETERS]
    for spec in NODE_PARAMETERS:
        value = values[spec.name]
        # type() and not ==: 80 == 80.0 and 1 == True, but ROS types 80 as an integer, which the node refuses.
        assert type(value) is type(spec.default), (spec.name, value)
        assert value == spec.default, spec.name


def test_yaml_comments_state_meaning_unit_and_range_of_each_parameter() -> None:
    entries = commented_entries(shipped_text())
    assert [name for name, _ in entries] == [spec.name for spec in NODE_PARAMETERS]
    for name, comments in entries:
        spec = SPECS_BY_NAME[name]
        assert comments, f"{name} has no comment"
        assert comments[-1] == type_line(spec), name
        assert " ".join(comments[:-1]) == spec.description, name


# ------------------------------------------------------------------------------------ the node on the file
def edited(values: dict[str, str]) -> str:
    """The shipped file with the given parameters' values replaced by the given YAML text."""
    text = shipped_text()
    for name, value in values.items():
        text, count = re.subn(rf"(?m)^(    {name}): .*$", rf"\g<1>: {value}", text)
        assert count == 1, name
    return text


def node_command(params_file: Path, *ros_args: str) -> list[str]:
    cmd = script_command()
    if cmd is None:
        pytest.skip("intent_node is not on PATH (pip install the package to test the console script)")
    return [*cmd, "--ros-args", "--params-file", str(params_file), *ros_args]


@pytest.fixture
def client(ros_context: object, executor: Any) -> Node:
    node = Node("params_probe", context=ros_context)
    executor.add_node(node)
    return node


@pytest.fixture
def node_on_file(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], dict[str, Any]]]:
    """intent_node in namespace /exo on a copy of the shipped file with four values changed."""
    changes = {
        "body_mass": "70.0",
        "leg_length": "0.92",
        "world_frame": '"treadmill"',
        "publish_preview": "false",
    }
    path = tmp_path / "wearer.yaml"
    path.write_text(edited(changes), encoding="utf-8")
    expected = {
        **{spec.name: spec.default for spec in NODE_PARAMETERS},
        **yaml.safe_load(path.read_text())["/**"]["ros__parameters"],
    }
    assert expected["body_mass"] == 70.0 and expected["publish_preview"] is False
    proc = subprocess.Popen(
        node_command(path, "-r", "__ns:=/exo"),
        env=child_env(ROS_DOMAIN_ID),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield proc, expected
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)


@pytest.mark.slow
def test_node_takes_the_values_of_its_params_file(
    node_on_file: tuple[subprocess.Popen[str], dict[str, Any]], client: Node, executor: Any
) -> None:
    proc, expected = node_on_file
    names = [spec.name for spec in NODE_PARAMETERS]
    service = client.create_client(GetParameters, "/exo/intent_node/get_parameters")  # "/**" fits /exo too
    assert spin_until(executor, lambda: service.service_is_ready() or proc.poll() is not None, START_TIMEOUT)
    # Sent as soon as the service is there; the node answers once it spins, after loading its library.
    future = service.call_async(GetParameters.Request(names=names))
    spin_until(executor, lambda: future.done() or proc.poll() is not None, timeout=START_TIMEOUT)
    if proc.poll() is not None:
        pytest.fail(f"node exited with {proc.returncode}:\n{proc.communicate()[1]}")
    assert future.done(), "no answer from /exo/intent_node/get_parameters within the start timeout"
    got = future.result().values
    assert {name: parameter_value_to_python(v) for name, v in zip(names, got)} == expected
    # The file's lines typed as ROS types them (80.0 a double, true a bool), not only as PyYAML does.
    kinds = {
        float: ParameterType.PARAMETER_DOUBLE,
        bool: ParameterType.PARAMETER_BOOL,
        str: ParameterType.PARAMETER_STRING,
    }
    assert [v.type for v in got] == [kinds[type(spec.default)] for spec in NODE_PARAMETERS]

    def subscriptions() -> set[str]:
        try:
            return {name for name, _ in client.get_subscriber_names_and_types_by_node("intent_node", "/exo")}
        except NodeNameNonExistentError:  # not discovered yet
            return set()

    inputs = {f"/exo/{topic}" for topic in INPUT_TOPICS}  # what the launch file remaps
    assert spin_until(executor, lambda: inputs <= subscriptions(), timeout=10.0), subscriptions()


@pytest.mark.parametrize(
    ("name", "value", "needles"),
    [
        ("body_mass", "300.0", ("body_mass", "300.0", "out of range [20, 250] kg")),
        ("leg_length", "1", ("leg_length", "floating-point", "[0.4, 1.5] m", "write 1.0")),  # an int
        ("publish_preview", "1", ("publish_preview", "true or false")),
    ],
)
def test_bad_value_in_params_file_stops_the_node_with_one_line(
    tmp_path: Path, name: str, value: str, needles: tuple[str, ...]
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(edited({name: value}), encoding="utf-8")
    assert_refused_with_one_line(path, *needles)


def test_a_params_file_that_does_not_exist_stops_the_node_with_one_line(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.yaml"
    assert_refused_with_one_line(missing, "--params-file", str(missing), "no such file")


def assert_refused_with_one_line(params_file: Path, *needles: str) -> None:
    """The node started on ``params_file`` exits with code 2 and one stderr line holding ``needles``."""
    proc = subprocess.run(
        node_command(params_file),
        env=child_env(ROS_DOMAIN_ID),
        capture_output=True,
        text=True,
        timeout=START_TIMEOUT,
        check=False,
    )
    assert proc.returncode == 2, proc
    assert_one_clear_line(proc, *needles)


# ------------------------------------------------------------------------------------------ installed files
@pytest.mark.parametrize("relative", [CONFIG, LAUNCH])
def test_installed_in_the_package_share_directory_as_in_the_checkout(relative: str) -> None:
    installed = Path(get_package_share_directory(PACKAGE)) / relative  # needs AMENT_PREFIX_PATH (Makefile)
    assert installed.is_file(), f"{installed} missing: setup.py's data_files, then make install"
    assert installed.read_bytes() == (REPO / relative).read_bytes(), f"{installed} is not the checkout's"


def test_launch_file_is_valid_python() -> None:
    path = REPO / LAUNCH
    compile(path.read_text(encoding="utf-8"), str(path), "exec")


# ---------------------------------------------------------------------------------------------- launch file
class RecordedCall:
    """A recording fake of a launch class: keeps the arguments it was constructed with, does nothing."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


FAKED_CLASSES = {
    "launch": ("LaunchDescription",),
    "launch.actions": ("DeclareLaunchArgument",),
    "launch.substitutions": ("LaunchConfiguration", "PathJoinSubstitution"),
    "launch_ros": (),
    "launch_ros.actions": ("Node",),
    "launch_ros.substitutions": ("FindPackageShare",),
}


@pytest.fixture
def recording_fakes(monkeypatch: pytest.MonkeyPatch) -> dict[str, type[RecordedCall]]:
    """Recording fakes of the launch classes the launch file uses, in sys.modules for this test only."""
    fakes: dict[str, type[RecordedCall]] = {}
    for module_name, class_names in FAKED_CLASSES.items():
        module = ModuleType(module_name)
        for class_name in class_names:
            fakes[class_name] = type(class_name, (RecordedCall,), {})
            setattr(module, class_name, fakes[class_name])
        monkeypatch.setitem(sys.modules, module_name, module)
    return fakes


def test_launch_file_declares_its_arguments_and_starts_intent_node(
    recording_fakes: dict[str, type[RecordedCall]],
) -> None:
    fake = recording_fakes
    description = runpy.run_path(str(REPO / LAUNCH))["generate_launch_description"]()
    assert isinstance(description, fake["LaunchDescription"])
    (entities,) = description.args
    declared = {e.args[0]: e.kwargs for e in entities if isinstance(e, fake["DeclareLaunchArgument"])}
    remap_arguments = ["com_topic", "grf_left_topic", "grf_right_topic"]
    assert list(declared) == ["params_file", "namespace", "use_sim_time", *remap_arguments]
    assert all(kwargs.get("description") for kwargs in declared.values())

    def render(value: object) -> str:
        """A substitution as launch would resolve it with every argument at its default."""
        if isinstance(value, str):
            return value
        if isinstance(value, fake["FindPackageShare"]):
            return get_package_share_directory(value.args[0])
        if isinstance(value, fake["PathJoinSubstitution"]):
            return str(Path(*(render(part) for part in value.args[0])))
        assert isinstance(value, fake["LaunchConfiguration"]), value
        return render(declared[value.args[0]]["default_value"])

    def argument_of(value: object) -> str:
        assert isinstance(value, fake["LaunchConfiguration"]), value
        return str(value.args[0])

    assert render(declared["params_file"]["default_value"]) == str(
        Path(get_package_share_directory(PACKAGE)) / CONFIG
    )
    assert render(declared["namespace"]["default_value"]) == ""
    assert render(declared["use_sim_time"]["default_value"]) == "false"

    (node,) = [e for e in entities if isinstance(e, fake["Node"])]
    assert not node.args
    kwargs = node.kwargs
    assert kwargs["package"] == PACKAGE
    assert kwargs["executable"] == "intent_node"
    assert "intent_node" in {
        ep.name for ep in distribution(PACKAGE).entry_points if ep.group == "console_scripts"
    }
    assert kwargs["name"] == "intent_node"
    assert argument_of(kwargs["namespace"]) == "namespace"
    params_file, overrides = kwargs["parameters"]
    assert argument_of(params_file) == "params_file"
    assert list(overrides) == ["use_sim_time"] and argument_of(overrides["use_sim_time"]) == "use_sim_time"
    remaps = {source: argument_of(target) for source, target in kwargs["remappings"]}
    assert remaps == dict(zip(INPUT_TOPICS, remap_arguments))
    assert {topic: render(declared[argument]["default_value"]) for topic, argument in remaps.items()} == {
        topic: topic for topic in INPUT_TOPICS
    }, "the remapping arguments default to the node's own topic names"
    assert kwargs["output"] == "screen"

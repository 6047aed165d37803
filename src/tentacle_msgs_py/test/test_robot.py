"""The robot description: PHYSICS.md defaults, the YAML file, parameters, bad values."""
import math
from pathlib import Path

import pytest

from tentacle_msgs_py import JOINTS, ContractError
from tentacle_msgs_py.robot import (
    PARAMETER_SPECS,
    Actuator,
    RobotDescription,
    Rod,
    default_robot_file,
    load_robot,
)


def test_defaults_are_physics_md():
    r = RobotDescription()
    assert (r.rod.length, r.rod.bending_stiffness, r.rod.mass_per_length) == (0.5, 0.157, 0.10)
    assert r.rod.damping_ratio == 0.005
    assert (r.stations.mid, r.stations.tip) == (0.25, 0.5)
    a = r.actuator("tip_y")
    assert (a.cable_offset, a.pulley_radius, a.gear_ratio) == (0.02, 0.01, 20.0)
    assert (a.motor_inertia, a.motor_friction) == (5e-6, 2e-5)
    assert math.isclose(a.tension_lever, 5e-4)  # b/r
    assert math.isclose(a.transmission, 40.0)  # r a / b
    # reflected inertia J (ra/b)^2 = 8e-3 kg m^2 (PHYSICS.md)
    assert math.isclose(a.motor_inertia * a.transmission**2, 8e-3)
    assert r.encoder.counts_per_rev == 2000
    assert (r.load_cell.range, r.load_cell.noise_rms) == (100.0, 0.02)
    assert r.sample_rate == 1000.0 and r.sample_period == 1e-3
    assert r.cabled_stations == ("tip",)


def test_shipped_robot_yaml_is_the_default_robot():
    f = default_robot_file()
    assert f is not None and f.name == "robot.yaml" and f.parent.name == "config"
    assert RobotDescription.from_yaml(f) == RobotDescription()
    assert load_robot() == RobotDescription()


def test_two_section_yaml():
    f = default_robot_file()
    r = RobotDescription.from_yaml(f.with_name("robot_two_section.yaml"))
    assert r.cabled_stations == ("mid", "tip") and r.is_cabled("mid_y")
    assert r.replace(cabled_stations=("mid", "tip")) == r


def test_parameter_round_trip_and_names():
    r = RobotDescription(rod=Rod(length=0.6), stations=RobotDescription().stations.__class__(
        mid=0.3, tip=0.6))
    p = r.to_parameters()
    assert p["robot.rod.length"] == 0.6
    assert p["robot.actuators.tip_y.gear_ratio"] == 20.0
    assert set(p) == set(PARAMETER_SPECS)
    assert RobotDescription.from_parameters(p) == r


def test_partial_parameters_keep_defaults():
    r = RobotDescription.from_parameters({"robot.actuators.tip_z.gear_ratio": 50})
    assert r.actuator("tip_z").gear_ratio == 50.0 and r.actuator("tip_y").gear_ratio == 20.0


def test_yaml_node_specific_overrides(tmp_path: Path):
    f = tmp_path / "r.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    robot:\n      rod:\n        bending_stiffness: 0.2\n"
        "rod_sim:\n  ros__parameters:\n    robot.rod.damping_ratio: 0.0\n"
    )
    r = RobotDescription.from_yaml(f)
    assert r.rod.bending_stiffness == 0.2 and r.rod.damping_ratio == 0.0


@pytest.mark.parametrize(
    "params, match",
    [
        ({"robot.rod.length": -1.0}, r"robot.rod.length: -1.0 is outside"),
        ({"robot.rod.bending_stiffness": math.nan}, "bending_stiffness: nan"),
        ({"robot.rod.lenght": 0.5}, "unknown robot parameter"),
        ({"robot.encoder.counts_per_rev": 2000.5}, "not an integer"),
        ({"robot.rod.mass_per_length": "heavy"}, "not a number"),
        ({"robot.cabled_stations": ["elbow"]}, "unknown station 'elbow'"),
        ({"robot.stations.tip": 0.4}, "must equal rod.length"),
        ({"robot.stations.mid": 0.7}, "must lie inside"),
    ],
)
def test_bad_parameters(params, match):
    with pytest.raises(ContractError, match=match):
        RobotDescription.from_parameters(params)


def test_bad_dataclass_values():
    with pytest.raises(ContractError, match="gear_ratio"):
        RobotDescription(actuators=tuple(Actuator(gear_ratio=-2.0) for _ in JOINTS))
    with pytest.raises(ContractError, match="actuators: 3 given"):
        RobotDescription(actuators=(Actuator(),) * 3)


def test_unknown_joint_lookup():
    with pytest.raises(ContractError, match="'elbow'"):
        RobotDescription().actuator("elbow")


def test_bad_files(tmp_path: Path):
    with pytest.raises(ContractError, match="No such file"):
        RobotDescription.from_yaml(tmp_path / "missing.yaml")
    (tmp_path / "a.yaml").write_text("robot: [1, 2")
    with pytest.raises(ContractError, match="not valid YAML"):
        RobotDescription.from_yaml(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text("/**:\n  foo: 1\n")
    with pytest.raises(ContractError, match="no 'ros__parameters'"):
        RobotDescription.from_yaml(tmp_path / "b.yaml")
    (tmp_path / "c.yaml").write_text("/**:\n  ros__parameters:\n    other: 1\n")
    with pytest.raises(ContractError, match="no 'robot' parameters"):
        RobotDescription.from_yaml(tmp_path / "c.yaml")


def test_frozen():
    with pytest.raises(AttributeError):
        RobotDescription().sample_rate = 5.0  # type: ignore[misc]

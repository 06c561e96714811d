"""Tests of ``nvp ros2``: help, argument errors and the one-line error without the ROS packages."""

import sys

import pytest

from launch_scripts.cli import main
from nvp.errors import MissingDependencyError


def test_help_lists_the_three_processes(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["ros2", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert all(name in out for name in ("demo", "sim", "planner"))


def test_missing_ros_packages_give_one_clear_line(monkeypatch, capsys):
    from robot.ros import require_ros

    monkeypatch.setitem(sys.modules, "rclpy", None)  # makes ``import rclpy`` fail
    with pytest.raises(MissingDependencyError, match="ros extra"):
        require_ros()
    for process in ("sim", "planner", "demo"):
        assert main(["ros2", process]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "install the ros extra" in err[0]


def test_bad_ros_arguments_are_one_line_errors(monkeypatch, capsys):
    pytest.importorskip("rclpy")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # restored afterwards
    assert main(["ros2", "planner", "--domain-id", "500"]) == 2
    assert "--domain-id must be between 0 and 101" in capsys.readouterr().err
    assert main(["ros2", "planner", "-p", "no_value"]) == 2
    assert "NAME:=VALUE" in capsys.readouterr().err


def test_robot_options_on_every_process(monkeypatch, capsys):
    for process in ("sim", "planner", "demo"):
        with pytest.raises(SystemExit):
            main(["ros2", process, "--help"])
        out = capsys.readouterr().out
        assert all(opt in out for opt in ("--robot PROFILE", "--base X,Y,YAW", "--torso"))
    pytest.importorskip("rclpy")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # restored afterwards
    for process in ("sim", "planner", "demo"):
        assert main(["ros2", process, "--robot", "ur5", "--torso", "0.2"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "ur5 holds no such joint" in err[0], err
    assert main(["ros2", "planner", "--robot", "kuka"]) == 2
    assert "unknown robot 'kuka'" in capsys.readouterr().err
    assert main(["ros2", "sim", "--robot", "ur5", "--initial-q=0,0,0"]) == 2
    assert "6 finite numbers" in capsys.readouterr().err

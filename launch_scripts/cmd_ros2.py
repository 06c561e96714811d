"""``nvp ros2 demo|sim|planner``: the ROS 2 (Jazzy) interface of the stack.

``nvp ros2 sim`` runs the simulated arm behind the topics, ``nvp ros2 planner`` the planner
node that drives whatever arm is on the wire, ``nvp ros2 demo`` both as two processes. Each
takes ``--robot pr2|panda|ur5|PROFILE.toml`` and ``--base X,Y,YAW``. Needs the ``ros`` extra
(rclpy and the message packages from pip); see docs/ros.md.
"""

from __future__ import annotations

import argparse

from launch_scripts import ros_demo, ros_planner, ros_sim_arm


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "ros2",
        help="ROS 2 nodes: the simulated arm, the planner, or both (demo)",
        description=(
            "The ROS 2 (Jazzy) interface: 'sim' runs a simulated arm and wrist camera behind the "
            "topics a real arm uses, 'planner' runs the planner node against whatever arm is on the wire, "
            "'demo' starts both as two processes (localhost-only discovery) and stops them on Ctrl-C. "
            "--robot pr2|panda|ur5|PROFILE.toml picks the arm (default pr2): the planner's model, the "
            "safety limits and the default joint names and trajectory topic are its profile's. "
            "Topic, joint and frame names are node parameters (-p NAME:=VALUE); see docs/ros.md."
        ),
    )
    procs = p.add_subparsers(dest="ros2_command", metavar="PROCESS", required=True)
    for name, module in (("demo", ros_demo), ("sim", ros_sim_arm), ("planner", ros_planner)):
        q = procs.add_parser(
            name, help=module.HELP, description=module.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
        )
        module.add_arguments(q)
        q.set_defaults(func=module.run)

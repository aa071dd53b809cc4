"""sim: the stand-in for Gazebo + ros_gz_bridge where Gazebo is not installed.

Publishes ``/clock`` (rosgraph_msgs/Clock) and ``/model/rover_blue/pose`` (geometry_msgs/Pose)
once per period and drives the rover with the latest ``/rover_blue_cmd_vel`` Twist, held until
the next one as DiffDrive holds it. The rover is the MuJoCo model built from the SDF world
(``backend: physics``, fidelity F2, real contacts) or F1's unicycle (``backend: kinematic``).

``lockstep: true`` advances one cycle as soon as the command for it arrived (bounded by
``lockstep_timeout_s``, after which the last command is held, as Gazebo would), so an episode
runs as fast as the nodes answer and the same inputs give the same run. Otherwise the sim runs
at ``real_time_factor`` against the wall clock. ``drop_fraction`` and ``delay_cycles`` inject
pose-message faults. The episode is :class:`marsnav.deploy.simcore.SimCore`: the closed loop's
plant and bookkeeping, batch of one. At the end it writes ``result_path`` (JSON) and exits.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, Twist
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from marsnav.deploy.core import quaternion_from_yaw
from marsnav.deploy.params import SIM_DEFAULTS, TOPICS, config_of, validate_sim
from marsnav.deploy.simcore import PoseFaults, SimCore, contact_dict, make_backend
from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario
from marsnav_ros.common import StopRequest, declare_parameters, run


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__("sim")
        p = declare_parameters(self, SIM_DEFAULTS)
        validate_sim(p)
        self.p = p
        if p["world_file"]:
            from marsnav.sdf import read_scenario

            self.scenario = read_scenario(p["world_file"])
        else:
            path = Path(p["scenario_json"])
            if not path.is_file():
                raise FileNotFoundError(f"scenario file not found: {path}")
            self.scenario = Scenario.from_dict(json.loads(path.read_text()))
        config = config_of(p)
        self.period_s = config.env.dt_s
        plant = make_backend(p["backend"], p["world_file"], config,
                             video_fps=p["video_fps"] if p["video_path"] else 0.0)
        self.core = SimCore(plant, self.scenario, config, p["initial_yaw_rad"])
        self.faults = PoseFaults(p["drop_fraction"], p["delay_cycles"], p["fault_seed"])
        self.clock_pub = self.create_publisher(Clock, TOPICS["clock"], 10)
        self.pose_pub = self.create_publisher(Pose, TOPICS["pose"], 10)
        self.create_subscription(Twist, TOPICS["cmd_vel"], self.on_cmd, 10)
        self.inbox: deque[tuple[float, float]] = deque()
        self.time_s = 0.0
        self.trajectory: list[list[float]] = []
        self.commands: list[list[float]] = []
        self.received: list[list[float]] = []
        self.missing = 0
        self.get_logger().info(f"backend {p['backend']}, lockstep {p['lockstep']}, "
                               f"world {p['world_file'] or p['scenario_json']}")

    # --- topics -------------------------------------------------------------------------------
    def on_cmd(self, msg: Twist) -> None:
        linear, angular = float(msg.linear.x), float(msg.angular.z)
        self.received.append([self.time_s, linear, angular])
        if not (math.isfinite(linear) and math.isfinite(angular)):
            # A real DiffDrive would take it; we refuse and say so: it is a controller bug.
            self.get_logger().error(f"non-finite command ({linear}, {angular}) ignored")
            return
        self.inbox.append((linear, angular))

    def publish_clock(self) -> None:
        sec = int(math.floor(self.time_s))
        self.clock_pub.publish(Clock(clock=Time(sec=sec, nanosec=int(round((self.time_s - sec) * 1e9)))))

    def publish_pose(self, pose: tuple[float, float, float]) -> None:
        msg = Pose()
        msg.position.x, msg.position.y, msg.position.z = float(pose[0]), float(pose[1]), 0.0
        qx, qy, qz, qw = quaternion_from_yaw(pose[2])
        msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = qx, qy, qz, qw
        self.pose_pub.publish(msg)

    # --- the episode --------------------------------------------------------------------------
    def wait_for_graph(self, stop: StopRequest) -> None:
        """Until both nodes subscribe the pose and every topic has its publisher and subscriber."""
        import rclpy

        deadline = time.monotonic() + self.p["expected_nodes_timeout_s"]
        needs = {TOPICS["pose"]: (0, 2), TOPICS["cmd_vel"]: (1, 0),
                 TOPICS["distance"]: (1, 1), TOPICS["direction"]: (1, 1)}
        while not stop and time.monotonic() < deadline:
            if all(self.count_publishers(t) >= pubs and self.count_subscribers(t) >= subs
                   for t, (pubs, subs) in needs.items()):
                return
            rclpy.spin_once(self, timeout_sec=0.05)
        if not stop:
            raise TimeoutError(f"the ROS graph did not come up within {self.p['expected_nodes_timeout_s']} s "
                               "(are obstacle_detector and motion_command running on this ROS_DOMAIN_ID?)")

    def wait_command(self, stop: StopRequest, timeout_s: float) -> bool:
        import rclpy

        deadline = time.monotonic() + timeout_s
        while not self.inbox and not stop and time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=min(0.05, max(deadline - time.monotonic(), 0.0)))
        return bool(self.inbox)

    def take_command(self) -> tuple[float, float] | None:
        """The newest received command (None: none arrived, DiffDrive holds the last)."""
        if not self.inbox:
            return None
        command = self.inbox[-1]
        self.inbox.clear()
        return command

    def loop(self, stop: StopRequest) -> None:
        import rclpy

        wall0 = time.monotonic()
        self.wait_for_graph(stop)
        graph_s = time.monotonic() - wall0
        pose = self.core.pose()
        self.trajectory.append([self.time_s, *pose])
        # Start-up handshake: discovery can complete on our side before the others see us, so
        # re-send the first pose (same instant, so motion_command acts on it once) until the
        # first command comes back.
        deadline = time.monotonic() + self.p["expected_nodes_timeout_s"]
        while not stop and not self.inbox and time.monotonic() < deadline:
            self.publish_clock()
            self.publish_pose(pose)
            self.wait_command(stop, 0.25)
        if not stop and not self.inbox:
            raise TimeoutError(f"no command from motion_command within {self.p['expected_nodes_timeout_s']} s "
                               "of the first pose; see its log")
        self.faults.filter(pose, first=True)
        episode_wall0 = time.monotonic()
        event: Event | str = Event.NONE
        rt_period = self.period_s / self.p["real_time_factor"]
        while not stop:
            command = self.take_command()
            self.missing = 0 if command is not None else self.missing + 1
            held = command if command is not None else self.core.held
            self.commands.append([self.time_s, *held, float(command is not None)])
            if event != Event.NONE:
                break
            if self.missing >= self.p["max_missing_commands"]:
                event = "stalled"
                self.get_logger().error(f"no command for {self.missing} cycles: ending the episode")
                break
            event = self.core.step(command)
            self.time_s = self.core.time_s
            pose = self.core.pose()
            self.trajectory.append([self.time_s, *pose])
            self.publish_clock()
            out = self.faults.filter(pose)
            if out is not None:
                self.publish_pose(out)
            if self.p["lockstep"]:
                wait = self.p["lockstep_timeout_s"] if out is not None else self.p["dropped_wait_s"]
                self.wait_command(stop, wait)
            else:
                end = time.monotonic() + rt_period
                while not stop and time.monotonic() < end:
                    rclpy.spin_once(self, timeout_sec=max(0.0, min(0.05, end - time.monotonic())))
        if stop:
            event = "interrupted"
        self.finish(event, time.monotonic() - episode_wall0, graph_s)

    def finish(self, event: Event | str, episode_wall_s: float, graph_s: float) -> None:
        label = event.label if isinstance(event, Event) else event
        sim_time = self.time_s
        batch = self.core.result()
        contacts = batch.extra.get("contact_events", [[]])[0]
        result: dict[str, Any] = {
            "event": label,
            "cycles": int(batch.steps[0]),
            "sim_time_s": sim_time,
            "wall_time_s": episode_wall_s,
            "speedup_vs_real_time": sim_time / episode_wall_s if episode_wall_s > 0 else None,
            "graph_startup_s": graph_s,
            "backend": self.p["backend"],
            "lockstep": self.p["lockstep"],
            "contacts": [contact_dict(c) for c in contacts],
            "min_clearance_m": float(batch.min_clearance_m[0]),
            "min_segment_clearance_m": float(batch.min_segment_clearance_m[0]),
            "path_length_m": float(batch.path_length_m[0]),
            "poses_dropped": self.faults.dropped,
            "missing_commands": int(sum(1 for c in self.commands if not c[3])),
            "scenario": self.scenario.to_dict(),
            "final_pose": list(self.core.pose()),
            "trajectory": self.trajectory,
            "commands": self.commands,
            "received": self.received,
        }
        if self.p["video_path"]:
            result["video"] = self.render_video()
        self.core.close()
        if self.p["result_path"]:
            path = Path(self.p["result_path"])
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(result, indent=1))
            tmp.replace(path)  # atomic: a reader never sees half a result
        self.get_logger().info(f"episode over: {label} after {batch.steps[0]} cycles "
                               f"({sim_time:.0f} s sim time in {episode_wall_s:.2f} s wall)")

    def render_video(self) -> str | None:
        """The MP4 of the recorded physics states, rendered after the episode (not in the loop)."""
        sims = getattr(self.core.plant, "sims", None)
        sim = sims[0] if sims else None
        if sim is None or not getattr(sim, "states", None):
            self.get_logger().warning("no video: only the MuJoCo physics backend records states")
            return None
        from marsnav.sim.episode import render_video

        return str(render_video(sim, Path(self.p["video_path"]), float(self.p["video_fps"]), (640, 480)))


def main(args: list[str] | None = None) -> None:
    sys.exit(run("sim", SimNode, args, loop=lambda node, stop: node.loop(stop)))


if __name__ == "__main__":
    main()

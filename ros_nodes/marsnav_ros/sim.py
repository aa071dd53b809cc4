"""sim: the stand-in for Gazebo + ros_gz_bridge where Gazebo is not installed.

Publishes ``/clock`` (rosgraph_msgs/Clock) and ``/model/rover_blue/pose`` (geometry_msgs/Pose,
once per control period of sim time) and drives the rover with the ``/rover_blue_cmd_vel``
Twists, each held until the next as DiffDrive holds it. The rover is the MuJoCo model built from
the SDF world (``backend: physics``, fidelity F2, real contacts), Gazebo's DART engine
(``dart``) or F1's unicycle (``kinematic``). The world is checked against the configuration at
start-up (refused by name, exit status 2).

Two modes:

* ``lockstep: true`` advances one period as soon as the controller's command for it arrived
  (bounded by ``lockstep_timeout_s`` of wall time), so an episode runs as fast as the nodes
  answer and the same inputs give the same run; ``/clock`` jumps a period at a time.
* ``lockstep: false`` (free-running) runs the physics at ``real_time_factor`` against the wall
  clock and publishes ``/clock`` after every physics step, as Gazebo's bridge does (unthrottled);
  the nodes answer when they can.

In both, ``command_latency_ms`` delays every command (sim time: the transport), a command that
has been in force ``env.dt_s + command_grace_s`` without a fresh one is treated as zero (the
sim's own stale-command rule: DiffDrive would hold it forever), and the zero Twists of the
``command_watchdog`` node (on ``/rover_blue_cmd_vel_stop``, which Gazebo's bridge maps onto
DiffDrive's topic too) are applied like any command, in the order of arrival, but never count as
the controller's (in lockstep, the controller's answer to a cycle's pose supersedes a watchdog
stop received while the sim waited for it: :meth:`SimNode.drain`). Every backend limits the
commands as DiffDrive does (the kinematic one with the configuration's limits,
:class:`marsnav.deploy.simcore.DiffDriveUnicyclePlant`); a non-finite command counts as zero. ``drop_fraction`` and ``delay_cycles`` inject pose-message faults.

**Disturbances** (the configuration's ``disturbance.*`` parameters, which only this node takes:
the controller nodes refuse them) are injected here as at F2, with F2's draws for the same
scenario (:mod:`marsnav.loop.disturbance`): every published cycle pose is the true pose measured by
the episode's ``PoseSensor`` (pose and heading noise, adversarial bias; a dropped pose,
``pose_dropout``, is the previous measurement published again, so the controller decides on it
as F2's loop does), while the sim's judge keeps the true pose; ``command_latency_s`` is the
latency of every command (the previous one acts that long into each period, in lockstep);
the scale errors scale every executed command. ``wheel_friction_scale`` must be the world
file's own (refused otherwise, exit status 2; the kinematic backend refuses any but 1). The pose
faults apply to the measured pose.

**One controller per rover.** While it takes the commands (at least every
:data:`GUARD_EVERY_S` of wall time, and at every control cycle) the sim looks at who publishes on
the two command topics (:mod:`marsnav.deploy.graph_guard`; parameters ``cmd_vel_publishers``,
default ``motion_command``, and ``stop_publishers``, default ``command_watchdog``). A publisher
that is not the graph's own is a fault, found at the sim time it was discovered (the sim owns the
clock): the rover is stopped at once and held (every later command refused) until it is at rest,
the episode ends ``foreign_publisher`` with the publisher named in the result's ``error``, and the
sim exits 1. The episode is :class:`marsnav.deploy.simcore.SimCore`. At the end the sim writes
``result_path`` (JSON), ``states_path`` (the physics states for a video rendered elsewhere) or
renders ``video_path`` itself, and exits.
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

from marsnav.deploy.graph_guard import ForeignPublisher
from marsnav.deploy.params import (
    CONFIG_DEFAULTS,
    EPISODE_STARTED,
    SIM_DEFAULTS,
    TOPICS,
    command_timeout_s,
    config_of,
    validate_sim,
)
from marsnav.deploy.quaternion import quaternion_from_yaw
from marsnav.deploy.scenario import scenario_of
from marsnav.deploy.simcore import (
    Pacer,
    PoseFaults,
    SimCore,
    contact_dict,
    friction_problem,
    make_backend,
)
from marsnav.env.rules import Event
from marsnav.sim.film import STATE_PERIOD_S
from marsnav_ros.common import (
    StopRequest,
    command_guard,
    declare_parameters,
    one_line,
    publishers_of,
    reader_node,
    run,
    unread,
)
from marsnav_ros.rclpy_private import take_all

SPIN_AHEAD_S = 0.001
"""A free-running sim runs the physics steps due within this much wall time (s) back to back,
publishing /clock after each, then waits for the next ones, taking the commands that arrive."""
CLOCK_REPEAT_S = 0.05
"""Lockstep: while the sim waits for a command, it re-publishes its clock this often (wall s)."""
POLL_S = 0.0005
"""While it waits, the sim takes the commands that arrived this often (wall s): they are
received to this resolution (5 ms of sim time at 10x real time)."""
BATCH_S = 0.01
"""At most this much sim time (s) of physics in one call between two looks at the commands
received; the steps still publish /clock one by one (MuJoCo runs them in one call where its
DiffDrive is steady: the same physics, less Python per step)."""
GUARD_EVERY_S = 0.005
"""While taking commands the sim looks at the command topics' publishers at least this often
(wall s; about 40 us a look): a foreign publisher is found within 50 ms of sim time of its
discovery at 10x real time, and in lockstep at the sim time it was discovered."""
POSE_READERS = 2
"""Subscriptions the pose publisher matches before the first pose goes out: the obstacle
detector's and motion_command's."""
HALT_PERIODS = 3
"""After a foreign publisher the sim runs at most this many periods (the rover held at zero)
for the rover to come to rest before it ends the episode."""


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__("sim")
        p = declare_parameters(self, SIM_DEFAULTS)
        validate_sim(p)
        self.p = p
        config = config_of(p)
        self.scenario = scenario_of(p["world_file"], p["scenario_json"], config)
        friction = friction_problem(p["backend"], p["world_file"], config)
        if friction is not None:
            raise ValueError(friction)
        self.period_s = config.env.dt_s
        self.timeout_s = command_timeout_s(p)
        # A film interpolates its frames between recorded states, whatever its speed and rate.
        recording = bool(p["video_path"] or p["states_path"])
        plant = make_backend(p["backend"], p["world_file"], STATE_PERIOD_S if recording else None,
                             limits=config.derived.diff_drive)
        self.core = SimCore(plant, self.scenario, config, p["initial_yaw_rad"], command_timeout_s=self.timeout_s,
                            latency_s=p["command_latency_ms"] / 1000.0)
        self.faults = PoseFaults(p["drop_fraction"], p["delay_cycles"], p["fault_seed"])
        self.clock_pub = self.create_publisher(Clock, TOPICS["clock"], 10)
        self._clock_msg = Clock(clock=Time(sec=0, nanosec=0))
        self.pose_pub = self.create_publisher(Pose, TOPICS["pose"], 10)
        self.guard = command_guard(self, p)
        self.topic_publishers = publishers_of(self)
        self._guarded_at = -math.inf
        # Taken by the episode loop itself (no executor: no Python between the physics steps
        # but the loop's own, see marsnav_ros.common.reader_node).
        self.inbox_node = reader_node(self, "inbox")
        # Who sent a command is the topic it came on: the controller's, or the watchdog's stops.
        self.cmd_subs = {source: self.inbox_node.create_subscription(Twist, TOPICS[topic], unread, 10)
                         for source, topic in (("controller", "cmd_vel"), ("watchdog", "stop_cmd_vel"))}
        # Commands taken from the subscription, not yet handed to the core.
        self.inbox: deque[tuple[str, float, float]] = deque()
        self.controller_arrived = False
        self.trajectory: list[list[float]] = []
        # The poses sent for each sample, before the pose faults: [t, x, y, yaw, 1.0 if it is the
        # previous measurement again (pose_dropout) else 0.0].
        self.measured: list[list[float]] = []
        self.commands: list[list[float]] = []
        self.received: list[list[Any]] = []
        self.missing = 0
        self.clock_messages = 0
        self.cycle_walls: list[float] = []  # lockstep: wall time at the start of each cycle
        self.achieved_rtf: float | None = None
        self.error: str | None = None
        mode = "lockstep" if p["lockstep"] else f"free-running at {p['real_time_factor']:g}x real time"
        changed = {k: v for k, v in config.flat().items() if k.startswith("disturbance.") and v != CONFIG_DEFAULTS[k]}
        injected = "" if config.disturbance.neutral else ", injecting " + ", ".join(
            f"{k}={v:g}" for k, v in changed.items())
        self.get_logger().info(f"backend {p['backend']}, {mode}, command latency {p['command_latency_ms']:g} ms, "
                               f"stale command after {self.timeout_s:g} s, world {p['world_file'] or p['scenario_json']}"
                               f"{injected}")

    # --- topics ---------------------------------------------------------------------------------
    def guard_commands(self, force: bool = False) -> None:
        """:class:`ForeignPublisher` when a command topic has a publisher that is not the
        graph's own (looked at every :data:`GUARD_EVERY_S` of wall time, or now with ``force``)."""
        now = time.monotonic()
        if self.core.halted is None and (force or now - self._guarded_at >= GUARD_EVERY_S):
            self._guarded_at = now
            self.guard.check(self.topic_publishers)

    def collect(self) -> None:
        """Take the commands that arrived (now, at the core's time), both topics merged in the
        order the middleware received them; first, who publishes them (:meth:`guard_commands`)."""
        self.guard_commands()
        arrived = [(info.get("received_timestamp") or 0, order, source, msg)
                   for source, sub in self.cmd_subs.items()
                   for order, (msg, info) in enumerate(take_all(sub, Twist))]
        for *_, source, msg in sorted(arrived, key=lambda a: a[:2]):
            self.on_cmd(msg, source)

    def on_cmd(self, msg: Twist, source: str) -> None:
        linear, angular = float(msg.linear.x), float(msg.angular.z)
        self.received.append([self.core.time_s, linear, angular, source])
        if not (math.isfinite(linear) and math.isfinite(angular)):
            # A real DiffDrive would pass it to the wheels; it counts as zero, and we say so.
            self.get_logger().error(f"non-finite command ({linear}, {angular}) from the {source}: taken as zero")
            linear = angular = 0.0
        self.inbox.append((source, linear, angular))
        if source == "controller":
            self.controller_arrived = True

    def wait(self, timeout_s: float) -> None:
        """Take what arrived, and again every :data:`POLL_S` until ``timeout_s`` has passed or a
        controller command came."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            self.collect()
            left = deadline - time.monotonic()
            if self.controller_arrived or left <= 0:
                return
            time.sleep(min(POLL_S, left))

    def publish_clock(self, tick: int | None = None) -> None:
        """``/clock`` at the core's time (or at physics step ``tick``); one message reused."""
        ns = round((self.core.tick if tick is None else tick) * self.core.tick_s * 1e9)
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(ns, 1_000_000_000)
        self.clock_pub.publish(self._clock_msg)
        self.clock_messages += 1

    def publish_pose(self, pose: tuple[float, float, float]) -> None:
        msg = Pose()
        msg.position.x, msg.position.y, msg.position.z = float(pose[0]), float(pose[1]), 0.0
        qx, qy, qz, qw = quaternion_from_yaw(pose[2])
        msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = qx, qy, qz, qw
        self.pose_pub.publish(msg)

    # --- the episode (main thread) --------------------------------------------------------------
    def drain(self, lockstep: bool = False) -> tuple[float, float] | None:
        """Hand the received commands to the core in order; the newest controller command, if any.

        ``lockstep``: every command received while the sim waited for this cycle's answer takes
        effect at the same instant (sim time stood still), so their order of arrival, which is
        the machine's scheduling, must not decide: the controller's answer to this cycle's
        pose is the cycle's command, and a watchdog stop received in the same wait is superseded
        by it (it says no fresh command came, and one did; the watchdog judges on its own
        reading of ``/clock``, which can show the next period before the command that let the
        sim get there is delivered to it). Without an answer, the watchdog's stop takes effect.
        Every command is still recorded as received."""
        self.collect()
        self.controller_arrived = False  # from here on, only a command still to come counts
        answered = lockstep and any(source == "controller" for source, *_ in self.inbox)
        newest = None
        while self.inbox:
            source, linear, angular = self.inbox.popleft()
            if answered and source == "watchdog":
                continue
            self.core.receive((linear, angular), source)
            if source == "controller":
                newest = (linear, angular)
        return newest

    def wait_controller(self, stop: StopRequest, timeout_s: float, repeat_clock: bool = False) -> bool:
        """Until a controller command is in the inbox (or ``timeout_s`` of wall time).
        ``repeat_clock``: publish the (unchanged) clock again every :data:`CLOCK_REPEAT_S`: in
        lockstep it moves once a period, and one lost message (best effort, a reader discovered
        late) would otherwise leave the controller waiting for its tick until the timeout."""
        deadline = time.monotonic() + timeout_s
        while not self.controller_arrived and not stop and time.monotonic() < deadline:
            self.wait(min(CLOCK_REPEAT_S, deadline - time.monotonic()))
            if repeat_clock and not self.controller_arrived:
                self.publish_clock()
        arrived, self.controller_arrived = self.controller_arrived, False
        return arrived

    def wait_for_graph(self, stop: StopRequest) -> None:
        """Until both nodes subscribe the pose and every topic has its publishers and subscribers."""
        deadline = time.monotonic() + self.p["expected_nodes_timeout_s"]
        watchdog = 1 if self.p["require_watchdog"] else 0
        needs = {TOPICS["pose"]: (0, 2), TOPICS["cmd_vel"]: (1, 1 + watchdog),
                 TOPICS["stop_cmd_vel"]: (watchdog, 1), TOPICS["distance"]: (1, 1), TOPICS["direction"]: (1, 1)}

        def missing() -> list[str]:
            self.guard_commands(force=True)  # a foreign publisher before the start: no episode
            return [f"{t} ({self.count_publishers(t)}/{pubs} publishers, {self.count_subscribers(t)}/{subs} "
                    "subscribers)" for t, (pubs, subs) in needs.items()
                    if self.count_publishers(t) < pubs or self.count_subscribers(t) < subs]

        while not stop and time.monotonic() < deadline:
            if not missing():
                return
            time.sleep(0.05)
        if not stop:
            nodes = "obstacle_detector, motion_command" + (" and command_watchdog" if watchdog else "")
            raise TimeoutError(f"the ROS graph did not come up within {self.p['expected_nodes_timeout_s']} s: "
                               f"missing {'; '.join(missing())} (are {nodes} running on this ROS_DOMAIN_ID?)")

    def handshake(self, stop: StopRequest) -> None:
        """The first pose, published once, when the pose publisher itself has matched both its
        readers (the detector's and motion_command's: :data:`POSE_READERS`), so that reliable
        delivery hands each of them exactly this one message, however late its side of the
        discovery completes. (Re-sending it until a command came, as before, made the detector
        answer every copy: an answer that arrived after motion_command's first decision was
        taken as the next pose's obstacle data, and every cycle of the episode ran on the
        previous pose's data, or not, depending on the timing.) ``/clock``, which
        motion_command needs before it acts, is re-sent until the first command comes back."""
        self.trajectory.append([self.core.time_s, *self.core.pose()])
        pose = self.measure()
        timeout_s = self.p["expected_nodes_timeout_s"]
        deadline = time.monotonic() + timeout_s
        while not stop and self.pose_pub.get_subscription_count() < POSE_READERS:
            if time.monotonic() >= deadline:
                raise TimeoutError(f"the pose publisher matched {self.pose_pub.get_subscription_count()} of its "
                                   f"{POSE_READERS} readers within {timeout_s} s (obstacle_detector, motion_command)")
            time.sleep(POLL_S)
        self.publish_clock()
        self.publish_pose(pose)
        if not self.wait_controller(stop, max(0.0, deadline - time.monotonic()), repeat_clock=True) and not stop:
            raise TimeoutError(f"no command from motion_command within {timeout_s} s of the first pose; see its log")
        self.faults.filter(pose, first=True)

    def measure(self) -> tuple[float, float, float]:
        """This cycle's pose for the controller (:meth:`SimCore.measured_pose`: the true pose
        under no pose disturbance), recorded."""
        reused = self.core.poses_reused
        pose = self.core.measured_pose()
        self.measured.append([self.core.time_s, *pose, float(self.core.poses_reused > reused)])
        return pose

    def sampled(self, event: Event) -> None:
        """A period boundary: look at the command topics' publishers, record the true pose and
        publish the measured one (unless a fault drops it)."""
        self.guard_commands(force=True)  # every control cycle
        self.trajectory.append([self.core.time_s, *self.core.pose()])
        out = self.faults.filter(self.measure())
        if out is not None:
            self.publish_pose(out)
        self.pose_out = out is not None

    def record_cycle(self, command: tuple[float, float] | None, time_s: float) -> bool:
        """Book the controller's answer to the pose of ``time_s`` (None: none came, the held
        command is booked); True when the controller is gone too long (the episode stalls)."""
        self.missing = 0 if command is not None else self.missing + 1
        shown = command if command is not None else self.core.held
        self.commands.append([time_s, *shown, float(command is not None)])
        return self.missing >= self.p["max_missing_commands"]

    def loop(self, stop: StopRequest) -> None:
        wall0 = time.monotonic()
        event: Event | str = Event.NONE
        episode_wall0 = time.monotonic()
        graph_s = 0.0
        try:
            self.wait_for_graph(stop)
            graph_s = time.monotonic() - wall0
            self.handshake(stop)
            self.get_logger().info(f"{EPISODE_STARTED} after {graph_s:.2f} s of graph start-up")
            episode_wall0 = time.monotonic()
            event = self.run_lockstep(stop) if self.p["lockstep"] else self.run_free(stop)
        except TimeoutError:
            raise
        except ForeignPublisher as error:
            self.error = one_line(error)
            event = "foreign_publisher"
            self.halt(error)
            raise
        except Exception as error:
            self.error = one_line(error)
            event = "error"
            raise
        finally:
            if stop:
                event = "interrupted"
            episode_wall_s = time.monotonic() - episode_wall0
            if event is not Event.NONE or stop:
                self.finish(event, episode_wall_s, graph_s)

    def halt(self, error: ForeignPublisher) -> None:
        """Stop the rover now and for good (the core refuses every later command), and run on
        until it is at rest (at most :data:`HALT_PERIODS` periods), the clock and poses going out."""
        self.get_logger().error(f"t={self.core.time_s:.2f} s: {error}")
        self.core.halt("foreign_publisher")
        self.inbox.clear()
        for _ in range(HALT_PERIODS):
            if self.core.at_rest:
                break
            sample = self.core.run_period()
            self.publish_clock()
            self.sampled(sample)

    def stalled(self) -> str:
        self.get_logger().error(f"no command from the controller for {self.missing} cycles: ending the episode")
        return "stalled"

    def run_lockstep(self, stop: StopRequest) -> Event | str:
        event: Event | str = Event.NONE
        self.pose_out = True
        while not stop:
            self.cycle_walls.append(time.monotonic())
            gone = self.record_cycle(self.drain(lockstep=True), self.core.time_s)
            if event != Event.NONE:
                return event
            if gone:
                return self.stalled()
            event = self.core.run_period()
            self.publish_clock()
            self.sampled(event)
            self.wait_controller(stop, self.p["lockstep_timeout_s"] if self.pose_out else self.p["dropped_wait_s"],
                                 repeat_clock=True)
        return event

    def run_free(self, stop: StopRequest) -> Event | str:
        pacer = Pacer(self.p["real_time_factor"])
        pacer.start(self.core.time_s)
        newest: tuple[float, float] | None = None
        core, batch = self.core, max(1, round(BATCH_S / self.core.tick_s))
        try:
            while not stop:
                command = self.drain()
                newest = command if command is not None else newest
                due = math.floor(pacer.due_s(SPIN_AHEAD_S) / core.tick_s + 1e-9)
                if due <= core.tick:  # ahead of the wall clock: wait, taking what arrives
                    self.wait(min(pacer.ahead_s(core.time_s + core.tick_s), 0.05))
                    continue
                first = core.tick
                event = core.advance_to(min(due, first + batch))
                for tick in range(first + 1, core.tick + 1):
                    self.publish_clock(tick)
                if event is not None:
                    self.sampled(event)
                    gone = self.record_cycle(newest, round(self.core.time_s - self.period_s, 9))
                    newest = None
                    if event != Event.NONE:
                        # Over: the clock stops; the controller's answer to the last pose (its
                        # stop on arrival) is still booked, as in lockstep.
                        self.wait_controller(stop, self.p["lockstep_timeout_s"])
                        self.record_cycle(self.drain(), self.core.time_s)
                        return event
                    if gone:
                        return self.stalled()

            return Event.NONE
        finally:
            self.achieved_rtf = pacer.achieved(self.core.time_s)

    def finish(self, event: Event | str, episode_wall_s: float, graph_s: float) -> None:
        label = event.label if isinstance(event, Event) else event
        sim_time = self.core.time_s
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
            "real_time_factor": None if self.p["lockstep"] else self.p["real_time_factor"],
            "achieved_real_time_factor": self.achieved_rtf,
            "command_latency_ms": self.p["command_latency_ms"],
            "command_timeout_s": self.timeout_s,
            "clock_messages": self.clock_messages,
            "cycle_wall_s": [round(b - a, 6) for a, b in zip(self.cycle_walls, self.cycle_walls[1:])],
            "physics_step_s": self.core.tick_s,
            "contacts": [contact_dict(c) for c in contacts],
            "min_clearance_m": float(batch.min_clearance_m[0]),
            "min_segment_clearance_m": float(batch.min_segment_clearance_m[0]),
            "path_length_m": float(batch.path_length_m[0]),
            "poses_dropped": self.faults.dropped,
            "poses_reused": self.core.poses_reused,
            "speed_factor": self.core.speed_factor,
            "turn_factor": self.core.turn_factor,
            "missing_commands": int(sum(1 for c in self.commands if not c[3])),
            "stops": self.core.stop_records(),
            "halted": None if self.core.halted is None else {"reason": self.core.halted,
                                                             "time_s": self.core.halted_at_s},
            "error": self.error,
            "scenario": self.scenario.to_dict(),
            "final_pose": list(self.core.pose()),
            "cpu_s": time.process_time(),
            "trajectory": self.trajectory,
            "measured": self.measured,
            "commands": self.commands,
            "received": self.received,
        }
        simulation = self.core.simulation
        states = getattr(simulation, "states", [])
        if self.p["states_path"] or self.p["video_path"]:
            from marsnav.deploy.video import save_states

            if not states:
                self.get_logger().warning("no video: the kinematic backend records no states")
            elif self.p["states_path"]:
                result["states"] = str(save_states(self.p["states_path"], states, simulation.trail))
        if self.p["result_path"]:
            path = Path(self.p["result_path"])
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(result, indent=1))
            tmp.replace(path)  # atomic: a reader never sees half a result
        self.get_logger().info(f"episode over: {label} after {batch.steps[0]} cycles "
                               f"({sim_time:.1f} s sim time in {episode_wall_s:.2f} s wall)")
        if self.p["video_path"] and states:
            self.render_video()
        self.core.close()

    def destroy_node(self) -> None:
        self.inbox_node.destroy_node()
        super().destroy_node()

    def render_video(self) -> None:
        """The MP4 of the recorded physics states, rendered after the episode (not in the loop)."""
        from marsnav.deploy.video import render_sim_states

        render_sim_states(self.core.simulation, Path(self.p["video_path"]), float(self.p["video_fps"]),
                          speed=float(self.p["video_speedup"]), config=config_of(self.p))


def main(args: list[str] | None = None) -> None:
    sys.exit(run("sim", SimNode, args, loop=lambda node, stop: node.loop(stop)))


if __name__ == "__main__":
    main()

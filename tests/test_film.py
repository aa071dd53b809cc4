"""The films: the frame schedule interpolated from recorded physics states (pure, then on a real
episode), the overlay's data and drawing, the render-only model, and the MP4s ``marsnav sim``,
``marsnav deploy`` and ``marsnav verify --video-worst`` write (probed with imageio's ffmpeg
reader)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from support import ASSIGNMENT, DEFAULT

from marsnav.cli import main
from marsnav.env.rules import Event
from marsnav.env.scenario import Scenario
from marsnav.sdf import write_world
from marsnav.sdf.world import SHIPPED_WORLD
from marsnav.sim.film import (
    FILM_FPS,
    FILM_SPEED,
    MAX_STEP_DEG,
    MAX_STEP_M,
    CycleMarks,
    FilmSettings,
    JointLayout,
    RecordedStates,
    frame_schedule,
    frame_times,
    interpolate,
    state_period_s,
    wrap_angle,
    yaw_of,
)
from marsnav.telemetry.log import StepRecord

# A free straight run of about 12 cycles: the shortest episode that drives, turns and stops.
FREE = Scenario([5.0, 5.0], [9.0, 8.0], [[20.0, 20.0], [20.0, 5.0]])
# qpos of a rover alone: its free joint (x y z, quaternion) and two wheel hinges.
LAYOUT = JointLayout(nq=9, linear=(0, 1, 2), angles=(7, 8), quaternions=(3,), rover_free=0)
DRIVE_M_S = 0.5
TURN_DEG_S = 10.0
"""The defaults' limits: ``env.speed_m_s`` and ``rover.max_turn_rate_deg_s``."""


def probe(path: Path) -> dict:
    """What a player sees of an MP4: imageio's ffmpeg reader's metadata and frame count."""
    import imageio.v2 as imageio

    reader = imageio.get_reader(path, format="ffmpeg")
    try:
        meta = dict(reader.get_meta_data())
        meta["frames"] = reader.count_frames()
    finally:
        reader.close()
    return meta


def quaternion_z(yaw: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], axis=-1)


def limit_run(period_s: float = 0.02) -> RecordedStates:
    """States every ``period_s`` of a rover at the limits: 10 s driving at 0.5 m/s, a 90° turn
    in place at 10°/s, 10 s driving again; wheel angles wrapped to (-π, π] as DART's come."""
    t = np.arange(0.0, 29.0 + 1e-9, period_s)
    yaw = np.radians(np.clip(t - 10.0, 0.0, 9.0) * TURN_DEG_S)
    x = DRIVE_M_S * np.minimum(t, 10.0)
    y = DRIVE_M_S * np.clip(t - 19.0, 0.0, None)
    qpos = np.zeros((t.size, 9))
    qpos[:, 0], qpos[:, 1], qpos[:, 2] = x, y, 0.3
    qpos[:, 3:7] = quaternion_z(yaw)
    wheel = (x + y) / 0.3 + np.radians(30.0) * np.clip(t - 10.0, 0.0, 9.0)
    qpos[:, 7], qpos[:, 8] = wrap_angle(wheel), wrap_angle(-wheel)
    return RecordedStates(t, qpos, np.floor(t / 0.1).astype(np.int64) + 1)


# --- the schedule (pure) ----------------------------------------------------------------------------

def test_the_default_film_moves_the_rover_at_most_0_1_m_and_2_deg_a_frame() -> None:
    schedule = frame_schedule(limit_run(), LAYOUT)
    moved = np.hypot(*np.diff(schedule.xy, axis=0).T)
    turned = np.degrees(np.abs(wrap_angle(np.diff(schedule.yaw))))
    assert moved.max() <= MAX_STEP_M and turned.max() <= MAX_STEP_DEG, (moved.max(), turned.max())
    assert (moved.max(), turned.max()) == pytest.approx(schedule.largest_step())
    # The bound is met with room at the limits: 0.5 m/s and 10°/s over 4/30 s.
    assert moved.max() == pytest.approx(DRIVE_M_S * FILM_SPEED / FILM_FPS, rel=1e-6)
    assert turned.max() == pytest.approx(TURN_DEG_S * FILM_SPEED / FILM_FPS, rel=1e-3)


def test_frames_are_every_speed_over_fps_sim_seconds_not_one_per_cycle() -> None:
    states = limit_run()
    schedule = frame_schedule(states, LAYOUT)
    held = int(round(1.0 * FILM_FPS))
    steps = np.diff(schedule.time_s[:-held])
    assert steps[:-1] == pytest.approx(np.full(steps.size - 1, FILM_SPEED / FILM_FPS))
    assert 0 < steps[-1] <= FILM_SPEED / FILM_FPS  # the last frame is the episode's end exactly
    assert schedule.time_s[0] == 0.0 and schedule.time_s[-1] == states.time_s[-1]
    assert np.all(schedule.time_s[-held:] == states.time_s[-1])  # the ending held for a second
    assert len(schedule) == int(29.0 / (FILM_SPEED / FILM_FPS)) + 1 + 1 + held  # + the exact end
    # A film of one frame per 1 s cycle would jump 0.5 m: the schedule's own bound must catch it.
    coarse = RecordedStates(states.time_s[::50], states.qpos[::50], states.trail_length[::50])
    assert frame_schedule(coarse, LAYOUT, fps=1.0, speed=1.0).largest_step()[0] == pytest.approx(0.5)


def test_interpolation_is_linear_in_position_slerp_in_rotation_and_short_way_in_hinges() -> None:
    qpos = np.zeros((2, 9))
    qpos[1, 0] = 1.0
    qpos[:, 3:7] = quaternion_z(np.radians([0.0, 90.0]))
    qpos[1, 3:7] *= -1  # the same rotation, the other sign: slerp must go the short way
    qpos[:, 7] = [3.0, -3.0]  # 0.283 rad apart across ±π, not 6 rad
    states = RecordedStates(np.array([0.0, 1.0]), qpos, np.array([1, 2]))
    out = interpolate(states, LAYOUT, np.array([0.25, 0.5, -1.0, 2.0]))
    assert out[0, 0] == pytest.approx(0.25) and out[1, 0] == pytest.approx(0.5)
    assert np.degrees(yaw_of(out[:2, 3:7])) == pytest.approx([22.5, 45.0])
    assert np.linalg.norm(out[:, 3:7], axis=1) == pytest.approx(np.ones(4))
    assert abs(wrap_angle(out[1, 7] - math.pi)) < 1e-9  # half way, at ±π
    assert out[2, 0] == 0.0 and out[3, 0] == 1.0  # held outside the recording


def test_state_period_is_a_whole_number_of_steps_near_20_ms() -> None:
    assert state_period_s(0.002) == pytest.approx(0.02)
    assert state_period_s(0.004) == pytest.approx(0.02)
    assert state_period_s(0.008) == pytest.approx(0.024)
    assert state_period_s(0.05) == pytest.approx(0.05)
    with pytest.raises(ValueError, match="finite and > 0"):
        state_period_s(0.0)


def test_film_settings_refuse_what_cannot_be_filmed() -> None:
    for bad in ({"speed": 0.0}, {"speed": math.nan}, {"speed": 61.0}, {"fps": 0.0}, {"fps": 240.0},
                {"size": (8, 8)}, {"size": (4000, 720)}, {"camera": "side"}):
        with pytest.raises(ValueError, match="film"):
            FilmSettings(**bad)
    assert frame_times(0.0, 1.0, 30.0, 4.0, hold_s=0.0).tolist() == pytest.approx([0.0, 4 / 30, 8 / 30, 12 / 30,
                                                                                   16 / 30, 20 / 30, 24 / 30, 28 / 30, 1.0])


@pytest.mark.parametrize("argv, says", [
    (["--video-speed", "0"], "argument --video-speed: must be a finite number > 0 and at most 60"),
    (["--video-speed", "nan"], "argument --video-speed"),
    (["--video-speed", "61"], "argument --video-speed"),
    (["--video-speed", "fast"], "argument --video-speed: must be a number"),
    (["--camera", "side"], "argument --camera: invalid choice"),
    (["--fps", "500"], "argument --fps"),
])
@pytest.mark.parametrize("command", ["sim", "deploy"])
def test_film_flags_are_one_line_usage_errors(command: str, argv: list[str], says: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    if command == "deploy" and argv[0] == "--fps":
        return  # deploy's films are 30 fps
    monkeypatch.chdir(tmp_path)
    assert main([command, "--out", str(tmp_path / "o"), *argv]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "o").exists()


# --- the overlay's data -----------------------------------------------------------------------------

def test_cycle_marks_from_a_rover_log_give_w_nom_at_the_nominal_speed() -> None:
    rows = [StepRecord.of_cycle(0.0, np.zeros(2), 0.0, np.array([1.0, 0.0]), np.array([0.5, 0.0]),
                                np.array([1.0, 0.0]), 3.0, np.array([9.0, 9.0]), 0.5, 0.0, False),
            StepRecord.of_cycle(1.0, np.zeros(2), 0.0, np.array([0.0, 1.0]), np.array([0.3, 0.2]),
                                np.array([1.0, 0.0]), 3.0, np.array([9.0, 9.0]), 0.4, 0.1, True),
            StepRecord.of_stale(2.0, np.zeros(2), 0.0, np.array([1.0, 0.0]), 3.0, np.array([9.0, 9.0]))]
    marks = CycleMarks.of_log(rows, 0.5)
    assert marks.nominal[:2].tolist() == [[0.5, 0.0], [0.0, 0.5]]
    assert marks.filtered[1].tolist() == [0.3, 0.2] and np.all(np.isnan(marks.filtered[2]))
    assert marks.active.tolist() == [False, True, False]
    assert marks.index_at(np.array([-0.5, 0.0, 0.99, 1.0, 7.0])).tolist() == [-1, 0, 0, 1, 2]


def test_a_log_row_cut_short_is_left_out_of_the_overlay(tmp_path: Path) -> None:
    from marsnav.deploy.video import read_cycles
    from marsnav.telemetry.log import RoverLogWriter

    log = tmp_path / "rover_log.txt"
    with RoverLogWriter(log) as writer:
        for t in (0.0, 1.0):
            writer.write(StepRecord.of_cycle(t, np.zeros(2), 0.0, np.array([1.0, 0.0]), np.array([0.5, 0.0]),
                                             np.array([1.0, 0.0]), 3.0, np.array([9.0, 9.0]), 0.5, 0.0, False))
    with open(log, "a") as handle:
        handle.write("2.0 1.0 0.5")  # motion_command is still writing it
    marks = read_cycles(log, 0.5)
    assert marks.time_s.tolist() == [0.0, 1.0]


def test_painted_marks_land_where_the_boulders_are() -> None:
    """The ground texture's row 0 is the plane's +y edge (MuJoCo's texture rows): a guarded rim,
    a fill and a shadow painted at a boulder must be found at that boulder's texels."""
    from marsnav.sim.overlay import GUARD_RIM_RGBA, Caster, MapMarks, paint_marks

    bounds, side = (0.0, 0.0, 10.0, 10.0), 1000  # 1 cm texels
    rgb = np.full((side, side, 3), 0.5)
    marks = MapMarks(np.array([[3.0, 7.0]]), 1.0, 2.6, bounds)
    sun = (0.0, 1.0, -1.0)  # shadows fall towards +y
    paint_marks(rgb, bounds, marks, (Caster((3.0, 7.0), 1.0, 1.0, 0.0, 2.0, True),), sun)

    def texel(x: float, y: float) -> np.ndarray:
        return rgb[int((10.0 - y) / 0.01), int(x / 0.01)]

    rim = GUARD_RIM_RGBA[3] * np.array(GUARD_RIM_RGBA[:3]) + (1 - GUARD_RIM_RGBA[3]) * 0.5
    assert np.allclose(texel(3.0 + 2.6, 7.0), rim, atol=0.05)  # on the rim, east of the boulder
    assert texel(3.0, 7.0 + 2.2)[0] < texel(3.0, 7.0 - 2.2)[0] - 0.1  # the shadow side is darker
    assert np.allclose(texel(8.0, 1.0), 0.5)  # far away: untouched
    assert np.allclose(texel(3.0 + 2.6, 3.0), 0.5)  # where a texture flipped in y would have put the rim


def test_the_inset_projection_is_where_mujoco_draws(tmp_path: Path) -> None:
    """:class:`PinholeView` (the map inset's 2-D trail and rover) against MuJoCo's own render of
    a red marker on the ground, from the inset's camera."""
    import mujoco

    from marsnav.sim.overlay import PinholeView

    xml = """<mujoco><visual><global offwidth="200" offheight="200"/></visual><worldbody>
      <light directional="true" dir="0 0 -1"/>
      <geom type="plane" size="12.5 12.5 1" pos="12.5 12.5 0" rgba="0.5 0.5 0.5 1"/>
      <geom type="box" size="0.2 0.2 0.01" pos="20 7 0.01" rgba="1 0 0 1"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (12.5, 12.5, 0.0)
    camera.distance, camera.azimuth, camera.elevation = 32.0, 90.0, -89.9
    renderer = mujoco.Renderer(model, 200, 200)
    try:
        renderer.update_scene(data, camera=camera)
        image = renderer.render()
    finally:
        renderer.close()
    red = np.argwhere((image[:, :, 0] > 150) & (image[:, :, 1] < 80))
    view = PinholeView.of_camera(np.array([12.5, 12.5, 0.0]), 32.0, 90.0, -89.9, 45.0, 200, 200)
    u, v = view.project(np.array([[20.0, 7.0]]))[0]
    assert red.size and abs(red[:, 1].mean() + 0.5 - u) < 1.0 and abs(red[:, 0].mean() + 0.5 - v) < 1.0


def test_the_render_model_is_the_physics_model_dressed() -> None:
    """Rendering assets only: every body, joint, inertia and collision shape of the physics model
    is in the film's model unchanged (the physics never sees the film's model at all)."""
    import mujoco

    from marsnav.sdf.reader import read_world
    from marsnav.sim.filmmaker import film_source
    from marsnav.sim.mjcf import build_mjcf

    world = read_world(SHIPPED_WORLD)
    physics = mujoco.MjModel.from_xml_string(build_mjcf(world).xml)
    film = film_source(world, (1280, 720)).model()
    assert (film.nq, film.nv, film.nbody, film.njnt) == (physics.nq, physics.nv, physics.nbody, physics.njnt)
    for name in ("body_mass", "body_inertia", "body_pos", "jnt_type", "jnt_qposadr", "qpos0"):
        assert np.array_equal(getattr(film, name), getattr(physics, name)), name
    colliding = [g for g in range(physics.ngeom) if physics.geom_contype[g] or physics.geom_conaffinity[g]]
    film_colliding = [g for g in range(film.ngeom) if film.geom_contype[g] or film.geom_conaffinity[g]]
    assert len(colliding) == len(film_colliding)
    for g, h in zip(colliding, film_colliding):
        for name in ("geom_type", "geom_size", "geom_pos", "geom_friction", "geom_contype", "geom_conaffinity"):
            assert np.array_equal(getattr(physics, name)[g], getattr(film, name)[h]), name


# --- a real episode's schedule and the films ---------------------------------------------------------

def test_the_default_episodes_film_schedule_is_smooth_in_the_rendered_model() -> None:
    """The shipped world and policy in MuJoCo: the rover's root link, placed by MuJoCo at each
    frame's interpolated state, moves at most 0.1 m and turns at most 2° between frames, and
    the frames start and end with the episode."""
    import mujoco

    from marsnav.compose.episode import run_episode  # noqa: F401 - the module the CLI runs
    from marsnav.compose.factory import build_stack
    from marsnav.compose.fidelities import episode_limit
    from marsnav.env.scenario import ScenarioBatch
    from marsnav.loop.closed_loop import run_closed_loop
    from marsnav.policy.loading import load_policy
    from marsnav.resources import DEPLOYED_POLICY, shipped_policy
    from marsnav.sdf.check import check_world
    from marsnav.sdf.reader import read_world
    from marsnav.sim.filmmaker import film_source, schedule_of
    from marsnav.sim.mjcf import DEFAULT_PHYSICS
    from marsnav.sim.plant import PhysicsPlant, engine_loader
    from marsnav.system.io import resolve_config

    policy = load_policy(shipped_policy(DEPLOYED_POLICY))
    config = resolve_config(None, policy.config)
    text = SHIPPED_WORLD.read_text(encoding="utf-8")
    world = read_world(SHIPPED_WORLD)
    scenario = check_world(world, config)
    plant = PhysicsPlant(1, config.env.dt_s, lambda _b, _i: text, engine_loader("mujoco"),
                         state_period_s=state_period_s(DEFAULT_PHYSICS.timestep_s))
    try:
        batch = run_closed_loop(plant, policy, build_stack(config, "F2"), ScenarioBatch.stack([scenario]),
                                episode_limit(config, "F2"))
        states = RecordedStates.of(plant.sims[0].states)
    finally:
        plant.close()
    source = film_source(world, (1280, 720))
    schedule, layout = schedule_of(source, states, FilmSettings())
    assert schedule.time_s[0] == 0.0 and schedule.time_s[-1] == pytest.approx(float(batch.time_s[0]))
    model = source.model()
    data = mujoco.MjData(model)
    body = model.jnt_bodyid[[j for j in range(model.njnt) if model.jnt_qposadr[j] == layout.rover_free][0]]
    poses = []
    for qpos in schedule.qpos:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        rot = data.xmat[body].reshape(3, 3)
        poses.append((data.xpos[body, 0], data.xpos[body, 1], math.atan2(rot[1, 0], rot[0, 0])))
    poses = np.array(poses)
    moved = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    turned = np.degrees(np.abs(wrap_angle(np.diff(poses[:, 2]))))
    assert moved.max() <= MAX_STEP_M and turned.max() <= MAX_STEP_DEG, (moved.max(), turned.max())
    assert moved.max() > 0.5 * DRIVE_M_S * FILM_SPEED / FILM_FPS  # it did drive, at speed


def _check_film(path: Path, summary: dict) -> None:
    meta = probe(path)
    assert meta["fps"] >= 25 and meta["size"][0] >= 1280 and meta["size"][1] >= 720, meta
    film = summary["film"]
    assert meta["frames"] == film["frames"] and meta["duration"] == pytest.approx(film["film_s"], abs=0.1)
    assert film["largest_step_m"] <= MAX_STEP_M and film["largest_step_deg"] <= MAX_STEP_DEG
    assert summary["video_render_s"] > 0 and film["render_s"] == summary["video_render_s"]


def test_marsnav_sim_writes_a_720p_30_fps_film(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    world = write_world(tmp_path / "free.sdf", FREE)
    out = tmp_path / "run"
    assert main(["sim", "--world", str(world), "--policy", "straight", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    _check_film(out / "episode.mp4", summary)
    assert summary["film"]["sim_s"] == pytest.approx(summary["time_s"])
    assert summary["film"]["frames"] == len(frame_times(0.0, summary["time_s"], FILM_FPS, FILM_SPEED))


@pytest.mark.slow
def test_marsnav_sim_with_dart_writes_the_same_kind_of_film(tmp_path: Path) -> None:
    from marsnav.sim.dart import dart_available

    if not dart_available():
        pytest.skip("the DART library is not built (make dart)")
    world = write_world(tmp_path / "free.sdf", FREE)
    out = tmp_path / "run"
    assert main(["sim", "--world", str(world), "--policy", "straight", "--out", str(out), "--physics", "dart",
                 "--camera", "follow"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    _check_film(out / "episode.mp4", summary)
    assert summary["physics"] == "dart" and summary["film"]["camera"] == "follow"


def test_a_small_film_renders_and_every_camera_draws_a_picture(tmp_path: Path) -> None:
    """A short episode's film through the real renderer and encoder (small, so fast), then one
    frame of each camera: pictures, not blank buffers, different from each other."""
    from marsnav.compose.episode import run_episode
    from marsnav.controllers import StraightLinePolicy
    from marsnav.sdf.reader import read_world
    from marsnav.sim.filmmaker import FilmRenderer, film_scene, film_source, schedule_of

    world_path = write_world(tmp_path / "free.sdf", FREE)
    summary = run_episode(world_path, StraightLinePolicy(), tmp_path / "run", ASSIGNMENT, size=(160, 96), plots=False)
    meta = probe(tmp_path / "run" / "episode.mp4")
    assert meta["frames"] == summary.film["frames"] and tuple(meta["size"]) == (160, 96)

    world = read_world(world_path)
    source = film_source(world, (160, 96))
    model = source.model()
    run = limit_run(0.1)
    qpos = np.repeat(model.qpos0[None, :], len(run.time_s), axis=0)
    qpos[:, :2] = run.qpos[:, :2] + FREE.rover  # the rover's free joint comes first in this world
    qpos[:, 3:7] = run.qpos[:, 3:7]
    states = RecordedStates(run.time_s, qpos, run.trail_length)
    pictures = {}
    for camera in ("follow", "overview", "both"):
        settings = FilmSettings(size=(160, 96), camera=camera)
        scene = film_scene(FREE, 1.0, 2.6, source, CycleMarks.empty(), run.qpos[:, :2] + FREE.rover, "test")
        schedule, _ = schedule_of(source, states, settings)
        renderer = FilmRenderer(source, settings, scene)
        try:
            pictures[camera] = renderer.frame(schedule, 50, schedule.xy, schedule.yaw).astype(np.float64)
        finally:
            renderer.close()
        assert pictures[camera].shape == (96, 160, 3) and pictures[camera].std() > 10, camera
    assert np.abs(pictures["follow"] - pictures["overview"]).mean() > 10
    assert np.abs(pictures["follow"] - pictures["both"]).mean() > 1  # the inset


@pytest.mark.slow
def test_marsnav_deploy_writes_a_720p_30_fps_film(tmp_path: Path) -> None:
    from marsnav.deploy.graph import build_workspace
    from marsnav.deploy.orchestrator import DEFAULT_POLICY, DEFAULT_WORLD, run_deployment

    workspace = build_workspace(tmp_path / "ws").parent
    summary = run_deployment(DEFAULT_WORLD, DEFAULT_POLICY, tmp_path / "out", workspace=workspace,
                             video=FilmSettings(camera="both"))
    assert summary.files["video"] == "rover.mp4"
    meta = probe(tmp_path / "out" / "rover.mp4")
    assert meta["fps"] >= 25 and tuple(meta["size"]) >= (1280, 720), meta
    assert meta["frames"] == len(frame_times(0.0, summary.sim_time_s, FILM_FPS, FILM_SPEED))


def test_verify_video_worst_films_the_worst_kept_episodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from marsnav.verification.films import trajectory_frames

    out = tmp_path / "campaign"
    assert main(["verify", "--policies", "straight_line", "--fidelity", "F0", "--filter", "off",
                 "--episodes", "12", "--workers", "1", "--out", str(out), "--no-progress", "--no-plots",
                 "--video-worst", "2"]) == 0
    films = sorted((out / "films").glob("worst_*.mp4"))
    assert [p.name[:9] for p in films] == ["worst_01_", "worst_02_"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rows"][0]["counts"]["collision"] >= 1  # the straight line hits a boulder: the worst
    meta = probe(films[0])
    assert meta["fps"] >= 25 and tuple(meta["size"]) == (1280, 720), meta
    # Its frames are the trajectory's, interpolated: a 0.5 m/s rover moves 0.067 m a frame at 4x.
    times, xy, _ = trajectory_frames(np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]]), 1.0, FILM_FPS, FILM_SPEED)
    assert np.hypot(*np.diff(xy, axis=0).T).max() == pytest.approx(0.5 * FILM_SPEED / FILM_FPS)
    assert "film " in capsys.readouterr().out


def test_verify_video_by_time_replays_the_slowest_successful_episodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--video-by time``: the slowest successful episodes over the oracle's time, replayed one
    scenario each (the replay's cycle count is checked against the campaign's), with captions
    that say so; a campaign of the random policy is refused before any work (exit 2)."""
    from marsnav.verification.films import slowest_episodes

    out = tmp_path / "campaign"
    assert main(["verify", "--policies", "tangent", "--fidelity", "F1", "--filter", "on", "--episodes", "30",
                 "--workers", "1", "--out", str(out), "--no-progress", "--no-plots",
                 "--video-worst", "2", "--video-by", "time"]) == 0
    films = sorted((out / "films").glob("slowest_*.mp4"))
    assert [p.name[:11] for p in films] == ["slowest_01_", "slowest_02_"]
    assert probe(films[0])["frames"] > probe(films[1])["frames"] * 0.5
    # The films are the two largest time ratios among the successful episodes.
    event = np.array([Event.REACHED_TARGET, Event.COLLISION, Event.REACHED_TARGET, Event.REACHED_TARGET])
    assert slowest_episodes(np.array([40.0, 99.0, 60.0, 35.0]), event, np.array([20.0, 10.0, 20.0, 10.0]), 2) == [3, 2]
    assert slowest_episodes(np.array([40.0]), np.array([Event.TIMEOUT]), np.array([20.0]), 2) == []
    capsys.readouterr()
    assert main(["verify", "--policies", "random", "--fidelity", "F1", "--episodes", "4", "--out",
                 str(tmp_path / "random"), "--video-worst", "1", "--video-by", "time"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the random policy" in err[0] and not (tmp_path / "random").exists()


def test_trajectory_films_turn_in_place_between_legs() -> None:
    from marsnav.verification.films import trajectory_frames

    legs = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.0], [0.5, 0.5]])  # east, turn, north
    times, xy, heading = trajectory_frames(legs, 1.0, 30.0, 4.0, hold_s=0.0)
    during_turn = (times > 1.0) & (times < 2.0)
    assert np.all(np.hypot(*(xy[during_turn] - [0.5, 0.0]).T) < 1e-12)  # in place
    assert np.all(np.diff(heading[during_turn]) > 0)  # turning left, steadily
    assert heading[times <= 1.0] == pytest.approx(0.0) and heading[times >= 2.0] == pytest.approx(math.pi / 2)
    assert np.degrees(np.abs(np.diff(heading))).max() <= 90.0 * 4.0 / 30.0 + 1e-9
    assert DEFAULT.env.speed_m_s == DRIVE_M_S and DEFAULT.rover.max_turn_rate_deg_s == TURN_DEG_S

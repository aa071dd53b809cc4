"""Issue 22: the world is what the safety filter guards, by geometry.

Every collision shape of a world, in the world frame (model, link and collision poses composed),
must be the ground or one of the guarded disks, and the rover must fit the filter's footprint;
gravity and the physics step must be sane. A world that breaks any of it is refused before the
rover moves, at F2 (MuJoCo) and F2-dart alike; ``--allow-unguarded-world`` runs it anyway and the
run reports every contact, against any obstacle, and exits 1. The worlds are written by
``marsnav world`` and edited as XML, as a user would edit them.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marsnav.cli import main
from marsnav.env.scenario import Scenario
from marsnav.sdf import SHIPPED_WORLD, parse_world
from marsnav.sdf.check import UnguardedWorldError, check_world, world_guard
from marsnav.sdf.frames import Transform
from marsnav.sdf.geometry import height_range, plan_reach
from marsnav.sdf.schema import Geometry, SdfError
from marsnav.system import SystemConfig

DEFAULT = SystemConfig()
FORTRESS_WORLD = SHIPPED_WORLD.with_name("mars_world_fortress.sdf")
GRAZED = Scenario([5.0, 12.5], [15.0, 12.5], [[10.0, 20.0], [22.0, 3.0]])
"""A straight drive along y = 12.5 to a target 10 m ahead; boulder_0 is guarded at (10, 20),
far from the path (the tests move its cylinder next to the path)."""

Edit = Callable[[ET.Element], None]


# --- worlds: written by `marsnav world`, edited as XML ---------------------------------------------

def written_world(tmp_path: Path, *, seed: int | None = None, scenario: Scenario | None = None) -> str:
    out = tmp_path / f"base_{seed}.sdf"
    flags = ["--seed", str(seed)] if scenario is None else ["--scenario", json.dumps(scenario.to_dict())]
    assert main(["world", *flags, "--out", str(out)]) == 0
    return out.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def seeded(tmp_path_factory: pytest.TempPathFactory) -> str:
    return written_world(tmp_path_factory.mktemp("seeded"), seed=3)


@pytest.fixture(scope="module")
def grazed(tmp_path_factory: pytest.TempPathFactory) -> str:
    return written_world(tmp_path_factory.mktemp("grazed"), scenario=GRAZED)


def model_of(root: ET.Element, name: str) -> ET.Element:
    return next(m for m in root.find("world").findall("model") if m.get("name") == name)


def edited(text: str, model: str, *edits: Edit) -> str:
    root = ET.fromstring(text)
    element = model_of(root, model)
    for edit in edits:
        edit(element)
    return ET.tostring(root, encoding="unicode")


def set_pose(path: str, pose: str, relative_to: str | None = None) -> Edit:
    """Give the element at ``path`` (``link``, ``link/collision``, ``.``: the model) a pose."""
    def edit(model: ET.Element) -> None:
        owner = model.find(path)
        element = owner.find("pose")
        if element is None:
            element = ET.Element("pose")
            owner.insert(0, element)
        element.text = pose
        if relative_to:
            element.set("relative_to", relative_to)
    return edit


def set_text(path: str, text: str) -> Edit:
    def edit(model: ET.Element) -> None:
        model.find(path).text = text
    return edit


def collision_geometry(xml: str) -> Edit:
    def edit(model: ET.Element) -> None:
        collision = model.find("link/collision")
        collision.remove(collision.find("geometry"))
        collision.append(ET.fromstring(f"<geometry>{xml}</geometry>"))
    return edit


def add_frame(xml: str) -> Edit:
    return lambda model: model.append(ET.fromstring(xml))


def remove(path: str) -> Edit:
    def edit(model: ET.Element) -> None:
        parent = model.find(path.rsplit("/", 1)[0]) if "/" in path else model
        parent.remove(model.find(path))
    return edit


def with_model(text: str, xml: str) -> str:
    root = ET.fromstring(text)
    root.find("world").append(ET.fromstring(xml))
    return ET.tostring(root, encoding="unicode")


def rock(name: str, x: float, y: float, geometry: str, z: float = 1.0) -> str:
    return (f"<model name='{name}'><static>true</static><pose>{x} {y} {z} 0 0 0</pose><link name='link'>"
            f"<collision name='collision'><geometry>{geometry}</geometry></collision></link></model>")


def centre_of(text: str, model: str) -> tuple[float, float]:
    x, y = model_of(ET.fromstring(text), model).find("pose").text.split()[:2]
    return float(x), float(y)


def refusal(text: str, config: SystemConfig = DEFAULT) -> str:
    with pytest.raises(SdfError) as error:
        check_world(parse_world(text, "edited.sdf"), config)
    message = str(error.value)
    assert "\n" not in message and message.startswith("edited.sdf: ")
    return message


# --- the shipped worlds pass -------------------------------------------------------------------------

@pytest.mark.parametrize("path", [SHIPPED_WORLD, FORTRESS_WORLD], ids=["harmonic", "fortress"])
def test_the_shipped_worlds_are_exactly_what_the_filter_guards(path: Path) -> None:
    world = parse_world(path.read_text(encoding="utf-8"), str(path))
    guard = world_guard(world, DEFAULT)
    assert guard.unguarded == ()
    assert [d.model for d in guard.disks] == [f"boulder_{i}" for i in range(6)]
    scenario = check_world(world, DEFAULT)
    assert scenario.boulders.tolist() == [list(d.centre) for d in guard.disks]


# --- anything the filter does not guard is refused, naming the element ----------------------------

def _refused_cases(seeded: str) -> dict[str, tuple[str, str]]:
    x, y = centre_of(seeded, "boulder_0")
    far = (x + 0.0, y)  # rock_7 is placed where boulder_0 is, so it sits where no start or target is
    return {
        "offset_by_link_pose": (edited(seeded, "boulder_0", set_pose("link", "0.5 0 0 0 0 0")),
                                "<link name='link'>/<collision name='collision'>: the cylinder's axis is 0.5 m "
                                "from its model's origin"),
        "offset_by_collision_pose": (edited(seeded, "boulder_0", set_pose("link/collision", "0 -0.7 0 0 0 0")),
                                     "the cylinder's axis is 0.7 m from its model's origin"),
        "offset_through_a_frame": (edited(seeded, "boulder_0",
                                          add_frame("<frame name='f'><pose>0.3 0.4 0 0 0 0</pose></frame>"),
                                          set_pose("link", "0 0 0 0 0 0", relative_to="f")),
                                   "the cylinder's axis is 0.5 m from its model's origin"),
        "rotated": (edited(seeded, "boulder_0", set_pose("link/collision", "0 0 0 1.5707963 0 0")),
                    "the cylinder's axis leans 90° from the vertical"),
        "rotated_and_lengthened": (edited(seeded, "boulder_0", set_pose("link/collision", "0 0 0 0 0.3 0"),
                                          set_text("link/collision/geometry/cylinder/length", "12")),
                                   "the cylinder's axis leans 17.19° from the vertical"),
        "lengthened": (edited(seeded, "boulder_0", set_text("link/collision/geometry/cylinder/length", "6")),
                       "its base is at z = -2 m, not on the ground"),
        "too_short": (edited(seeded, "boulder_0", set_pose(".", f"{x!r} {y!r} 0.25 0 0 0"),
                             set_text("link/collision/geometry/cylinder/length", "0.5")),
                      "its top is at z = 0.5 m, below the rover's 0.8 m"),
        "a_box": (edited(seeded, "boulder_0", collision_geometry("<box><size>2 2 2</size></box>")),
                  "<model name='boulder_0'>/<link name='link'>/<collision name='collision'>: is a box"),
        "a_sphere": (edited(seeded, "boulder_0", collision_geometry("<sphere><radius>1</radius></sphere>")),
                     "is a sphere"),
        "rock_7_a_box": (with_model(seeded, rock("rock_7", *far, "<box><size>1 1 2</size></box>")),
                         "<model name='rock_7'>/<link name='link'>/<collision name='collision'>: is a box"),
        "rock_7_a_wider_cylinder": (with_model(seeded, rock("rock_7", *far, "<cylinder><radius>1.4</radius>"
                                                                        "<length>2</length></cylinder>")),
                                    "<model name='rock_7'>/<link name='link'>/<collision name='collision'>: has "
                                    "radius 1.4 m, but the safety filter guards boulders of env.boulder_radius_m = 1 m"),
        "not_static": (edited(seeded, "boulder_0", set_text("static", "false")),
                       "<model name='boulder_0'> is not static"),
        "without_collision": (edited(seeded, "boulder_0", remove("link/collision")),
                              "<model name='boulder_0'> has no collision shape"),
        "tilted_ground": (edited(seeded, "ground_plane", set_pose("link/collision", "0 0 0 0.1 0 0")),
                          "<model name='ground_plane'>/<link name='link'>/<collision name='collision'>: a plane "
                          "with normal (0, -0.0998, 0.995) in the world is not the ground"),
        "raised_ground": (edited(seeded, "ground_plane", set_pose("link/collision", "0 0 0.3 0 0 0")),
                          "the ground plane is at z = 0.3 m"),
        "large_chassis": (edited(seeded, "rover_blue", set_text("link[@name='chassis']/collision/geometry/box/size",
                                                                "3 1.4 0.5")),
                          "<model name='rover_blue'>/<link name='chassis'>/<collision name='collision'>: reaches "
                          "2.119 m from the rover's reference point (its model origin) in plan view, beyond "
                          "filter.footprint_m = 1.581 m"),
        "wheel_moved_out": (edited(seeded, "rover_blue", set_pose("link[@name='left_wheel']/collision",
                                                                  "0 0 2 0 0 0")),
                            "<link name='left_wheel'>/<collision name='collision'>: reaches"),
    }


REFUSED = ["offset_by_link_pose", "offset_by_collision_pose", "offset_through_a_frame", "rotated",
           "rotated_and_lengthened", "lengthened", "too_short", "a_box", "a_sphere", "rock_7_a_box",
           "rock_7_a_wider_cylinder", "not_static", "without_collision", "tilted_ground", "raised_ground",
           "large_chassis", "wheel_moved_out"]


@pytest.mark.parametrize("case", REFUSED)
def test_anything_the_filter_does_not_guard_is_refused_naming_the_element(seeded: str, case: str) -> None:
    text, words = _refused_cases(seeded)[case]
    message = refusal(text)
    assert words in message, message
    with pytest.raises(UnguardedWorldError):
        check_world(parse_world(text, "edited.sdf"), DEFAULT)


def test_poses_are_composed_in_the_world_frame_before_judging(seeded: str) -> None:
    """Offsets that cancel, and rotations about z, leave the disk the filter guards."""
    x, y = centre_of(seeded, "boulder_0")
    world = edited(seeded, "boulder_0", set_pose("link", "0.5 -0.25 0 0 0 0.7"),
                   set_pose("link/collision", f"{-0.5 * math.cos(0.7) + 0.25 * math.sin(0.7)!r} "
                                              f"{0.5 * math.sin(0.7) + 0.25 * math.cos(0.7)!r} 0 0 0 -1.1"))
    scenario = check_world(parse_world(world, "cancelled.sdf"), DEFAULT)
    assert scenario.boulders[0] == pytest.approx([x, y], abs=1e-12)


def test_a_cylinder_of_any_name_is_a_guarded_boulder(seeded: str) -> None:
    """The scenario's boulders come from geometry: a rock called rock_7 that is a boulder is
    guarded (in the scenario), and a boulder_<i> that is not is refused."""
    original = check_world(parse_world(seeded, "seeded.sdf"), DEFAULT)
    text = edited(seeded, "boulder_2", lambda m: m.set("name", "rock_7"))
    scenario = check_world(parse_world(text, "renamed.sdf"), DEFAULT)
    assert scenario == original
    assert [d.model for d in world_guard(parse_world(text), DEFAULT).disks][2] == "rock_7"


def test_the_unguarded_override_keeps_only_the_guarded_disks(seeded: str) -> None:
    text, _ = _refused_cases(seeded)["offset_by_link_pose"]
    world = parse_world(text, "offset.sdf")
    scenario = check_world(world, DEFAULT, allow_unguarded=True)
    assert scenario.num_boulders == 5  # boulder_0 is not one the filter can guard
    assert len(world_guard(world, DEFAULT).unguarded) == 1


def test_a_larger_footprint_setting_admits_a_larger_chassis(seeded: str) -> None:
    text, _ = _refused_cases(seeded)["large_chassis"]
    world = parse_world(text, "large.sdf")
    assert world_guard(world, DEFAULT.replace(**{"filter.footprint_m": 2.12})).unguarded == ()


# --- physics: gravity and the step -------------------------------------------------------------------

@pytest.mark.parametrize(("tag", "value", "words"), [
    ("gravity", "0 0 -0.1", "<gravity>: 0.1 m/s² is outside [1, 25] m/s²"),
    ("gravity", "0 0 -100", "<gravity>: 100 m/s² is outside [1, 25] m/s²"),
    ("gravity", "1 0 -3.73", "<gravity>: 1 0 -3.73 does not point straight down"),
    ("gravity", "0 0 3.73", "<gravity>: 0 0 3.73 does not point straight down"),
    ("max_step_size", "1e-9", "<physics>/<max_step_size>: 1e-09 s is outside [0.0001, 0.01] s"),
    ("max_step_size", "10", "<physics>/<max_step_size>: 10 s is outside [0.0001, 0.01] s"),
    ("max_step_size", "0.003", "<physics>/<max_step_size>: 0.003 s does not divide the control period"),
])
def test_bad_gravity_and_steps_are_refused(seeded: str, tag: str, value: str, words: str) -> None:
    root = ET.fromstring(seeded)
    root.find(f".//{tag}").text = value
    message = refusal(ET.tostring(root, encoding="unicode"))
    assert f"edited.sdf: <world name='mars'>/{words}" in message, message


def test_a_moving_link_too_light_for_the_solver_is_refused(seeded: str) -> None:
    text = edited(seeded, "rover_blue", set_text("link[@name='caster']/inertial/mass", "1e-9"))
    assert "<model name='rover_blue'>/<link name='caster'>/<inertial>: mass 1e-09 kg" in refusal(text)


# --- the geometry the checks measure ------------------------------------------------------------------

unit = st.floats(-1.0, 1.0, allow_nan=False)
angles = st.floats(-math.pi, math.pi, allow_nan=False)
sizes = st.floats(0.05, 3.0, allow_nan=False)


def surface_points(geometry: Geometry, pose: Transform, n: int = 2000) -> np.ndarray:
    """Points on the solid's boundary (dense on the edges where the extremes are)."""
    rng = np.random.default_rng(0)
    kind, size = geometry.kind, geometry.size
    if kind == "box":
        local = rng.uniform(-0.5, 0.5, (n, 3)) * size
        local[:, rng.integers(0, 3)] = 0.0
        corners = np.array([[a, b, c] for a in (-.5, .5) for b in (-.5, .5) for c in (-.5, .5)]) * size
        local = np.vstack([local, corners])
    elif kind == "sphere":
        v = rng.normal(size=(n, 3))
        local = size[0] * v / np.linalg.norm(v, axis=1, keepdims=True)
    elif kind == "cylinder":
        t = np.linspace(0, 2 * math.pi, n, endpoint=False)
        ring = np.stack([size[0] * np.cos(t), size[0] * np.sin(t), np.zeros(n)], axis=1)
        local = np.vstack([ring + [0, 0, size[1] / 2], ring - [0, 0, size[1] / 2]])
    else:  # capsule: the two hemispheres' spheres hold every extreme
        v = rng.normal(size=(n, 3))
        ball = size[0] * v / np.linalg.norm(v, axis=1, keepdims=True)
        local = np.vstack([ball + [0, 0, size[1] / 2], ball - [0, 0, size[1] / 2]])
    return local @ pose.rotation.T + pose.translation


@settings(max_examples=60)
@given(kind=st.sampled_from(["box", "sphere", "cylinder", "capsule"]), a=sizes, b=sizes, c=sizes,
       roll=angles, pitch=angles, yaw=angles, x=unit, y=unit, z=unit, px=unit, py=unit)
def test_plan_reach_and_height_range_bound_the_solid_tightly(kind, a, b, c, roll, pitch, yaw, x, y, z, px, py):
    size = {"box": (a, b, c), "sphere": (a,), "cylinder": (a, b), "capsule": (a, b)}[kind]
    geometry, pose = Geometry(kind, size), Transform.from_xyz_rpy(x, y, z, roll, pitch, yaw)
    points = surface_points(geometry, pose)
    sampled = float(np.max(np.hypot(points[:, 0] - px, points[:, 1] - py)))
    reach = plan_reach(geometry, pose, (px, py))
    assert sampled <= reach + 1e-9  # never an underestimate: the checks are sound
    assert reach <= sampled + 0.01 * max(size)  # and tight
    low, high = height_range(geometry, pose)
    assert low <= points[:, 2].min() + 1e-9 and points[:, 2].max() <= high + 1e-9
    assert high - low <= np.ptp(points[:, 2]) + 0.01 * max(size)


def test_an_upright_cylinder_reaches_its_radius_beyond_its_centre() -> None:
    pose = Transform.from_xyz_rpy(3.0, 4.0, 1.0, 0.0, 0.0, 0.9)
    assert plan_reach(Geometry("cylinder", (1.0, 2.0)), pose, (0.0, 0.0)) == 6.0
    assert height_range(Geometry("cylinder", (1.0, 2.0)), pose) == (0.0, 2.0)


# --- at F2 and F2-dart: refused before the rover moves ------------------------------------------------

def sim(world: Path, out: Path, physics: str, *flags: str) -> int:
    return main(["sim", "--world", str(world), "--policy", "straight", "--out", str(out), "--no-video",
                 "--physics", physics, *flags])


def dart_built() -> bool:
    from marsnav.sim import dart

    return dart.library_path().is_file()


PHYSICS = ["mujoco", pytest.param("dart", marks=pytest.mark.skipif(not dart_built(), reason="DART not built"))]


@pytest.mark.parametrize("physics", PHYSICS)
@pytest.mark.parametrize("case", ["offset_by_link_pose", "offset_by_collision_pose", "rotated", "lengthened",
                                  "too_short", "a_box", "rock_7_a_box", "large_chassis"])
def test_sim_refuses_an_unguarded_world_before_the_rover_moves(seeded, tmp_path, capsys, physics, case):
    text, words = _refused_cases(seeded)[case]
    world = tmp_path / f"{case}.sdf"
    world.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert sim(world, out, physics) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"marsnav sim: error: {world}: ") and words in err[0], err
    assert err[0].endswith("(--allow-unguarded-world runs it anyway, as an unsafe world)")
    assert list(out.iterdir()) == []  # nothing driven, nothing written


@pytest.mark.parametrize("physics", PHYSICS)
@pytest.mark.parametrize(("tag", "value"), [("gravity", "0 0 -0.1"), ("max_step_size", "1e-9"),
                                            ("max_step_size", "10")])
def test_sim_refuses_bad_gravity_and_steps_with_exit_2(seeded, tmp_path, capsys, physics, tag, value):
    """1e-9 s used to hang ``sim --physics dart`` (a billion native steps per cycle), 10 s to fail
    after loading."""
    root = ET.fromstring(seeded)
    root.find(f".//{tag}").text = value
    world = tmp_path / "physics.sdf"
    world.write_text(ET.tostring(root, encoding="unicode"), encoding="utf-8")
    out = tmp_path / "out"
    assert sim(world, out, physics) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"<{tag}>" in err[0] and "is outside" in err[0], err
    assert list(out.iterdir()) == []


# --- run anyway: every contact is reported, and the run exits 1 --------------------------------------

def grazing(grazed: str, tmp_path: Path) -> Path:
    """boulder_0's cylinder moved (by its link's pose) from (10, 20) to 5 cm into the left wheel's
    path: the filter guards the disk at (10, 20), the rover grazes the cylinder and still reaches
    the target, which used to exit 0 with 'reached_target' and the contacts in the summary."""
    world = tmp_path / "grazing.sdf"
    world.write_text(edited(grazed, "boulder_0", set_pose("link", "0 -5.9 0 0 0 0")), encoding="utf-8")
    return world


def rock_on_the_path(grazed: str, tmp_path: Path) -> Path:
    """A box called rock_7 straight ahead: no check looked at it, and no contact counted it."""
    world = tmp_path / "rock_7.sdf"
    world.write_text(with_model(grazed, rock("rock_7", 8.5, 12.5, "<box><size>1 1 2</size></box>")), encoding="utf-8")
    return world


@pytest.mark.parametrize("physics", PHYSICS)
def test_a_grazed_unguarded_boulder_fails_the_run_though_the_target_is_reached(grazed, tmp_path, capsys, physics):
    world, out = grazing(grazed, tmp_path), tmp_path / "out"
    assert sim(world, out, physics) == 2  # refused without the flag
    capsys.readouterr()
    assert sim(world, out, physics, "--allow-unguarded-world") == 1
    err = capsys.readouterr().err.strip().splitlines()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["event"] == "reached_target" and summary["contacts"] >= 1
    assert summary["footprint_breach"] is True  # at F2 the breach is the physical contact
    assert {e["boulder"] for e in summary["contact_events"]} == {"boulder_0"}
    assert err[0].startswith("marsnav sim: warning: unguarded world (--allow-unguarded-world): ")
    assert "<model name='boulder_0'>" in err[0] and "is 5.9 m from its model's origin" in err[0]
    assert err[-1].startswith("marsnav sim: the rover touched boulder_0 (")
    assert "a run with a contact fails" in err[-1] and "episode ended" not in err[-1]


@pytest.mark.parametrize("physics", PHYSICS)
def test_a_rock_of_any_name_is_counted_as_a_contact(grazed, tmp_path, capsys, physics):
    world, out = rock_on_the_path(grazed, tmp_path), tmp_path / "out"
    short = tmp_path / "short.yaml"
    short.write_text("env:\n  max_steps: 4\n")  # F2's limit: about 30 cycles; it hits the box at ~3 s
    assert sim(world, out, physics, "--allow-unguarded-world", "--config", str(short)) == 1
    err = capsys.readouterr().err.strip().splitlines()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["contacts"] >= 1 and summary["contact_time_s"] > 1.0
    first = summary["contact_events"][0]
    assert first["boulder"] == "rock_7" and first["time_s"] == pytest.approx(3.25, abs=0.1)
    assert "<model name='rock_7'>/<link name='link'>/<collision name='collision'>: is a box" in err[0]
    assert err[-1].startswith(f"marsnav sim: the episode ended in {summary['event']} after ")
    assert "the rover touched rock_7 (" in err[-1]

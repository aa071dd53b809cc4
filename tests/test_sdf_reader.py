"""The SDF reader: SDFormat 1.9 frame semantics against hand-computed poses, and errors that name
the offending element."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marsnav.env.scenario import Scenario
from marsnav.sdf import SdfError, parse_world, world_sdf
from marsnav.sdf.frames import Transform, rotation_rpy

START = (6.0, 8.0)


def rover():
    sc = Scenario(START, [20.0, 20.0], [[12.0, 3.0]])
    return parse_world(world_sdf(sc), "world.sdf").models["rover_blue"]


def test_lecture_rover_world_poses_match_hand_computed_values():
    """DESIGN.md §5: chassis (0.5, 0, 0.4) in the model; wheels (−0.5, ±0.6, 0) in the chassis
    with roll −1.5707; caster at caster_frame = (0.8, 0, −0.2) in the chassis."""
    m = rover()
    x, y = START
    expected = {
        "chassis": (x + 0.5, y, 0.4),
        "left_wheel": (x, y + 0.6, 0.4),
        "right_wheel": (x, y - 0.6, 0.4),
        "caster": (x + 1.3, y, 0.2),
    }
    for name, position in expected.items():
        np.testing.assert_allclose(m.links[name].pose.translation, position, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(m.links["left_wheel"].pose.rotation, rotation_rpy(-1.5707, 0, 0), atol=1e-15)
    np.testing.assert_allclose(m.frames["caster_frame"].translation, (x + 1.3, y, 0.2), atol=1e-12)
    # Joint frames default to the child link; the wheel axles point along the model's +y.
    np.testing.assert_allclose(m.joints["left_wheel_joint"].pose.translation, (x, y + 0.6, 0.4), atol=1e-12)
    np.testing.assert_allclose(m.joints["caster_wheel"].pose.translation, (x + 1.3, y, 0.2), atol=1e-12)
    # The model origin is the wheel-axle midpoint on the ground; wheels and caster touch z = 0.
    np.testing.assert_allclose(m.pose.translation, (x, y, 0.0))
    axle = (m.links["left_wheel"].pose.translation + m.links["right_wheel"].pose.translation) / 2
    np.testing.assert_allclose(axle[:2], START)
    assert m.links["left_wheel"].pose.translation[2] - 0.4 == pytest.approx(0.0)
    assert m.links["caster"].pose.translation[2] - 0.2 == pytest.approx(0.0)
    assert m.frame_attached_link["__model__"] == "chassis"
    assert m.frame_attached_link["caster_frame"] == "chassis"


FRAMES_WORLD = """<?xml version="1.0"?>
<sdf version="1.9">
  <world name="w">
    <frame name="site"><pose>10 0 0 0 0 1.5707963267948966</pose></frame>
    <model name="m" canonical_link="base">
      <pose relative_to="site">1 0 0 0 0 0</pose>
      <link name="base"><pose>0 0 1 0 0 0</pose></link>
      <frame name="f1" attached_to="base"><pose>1 0 0 0 0 90</pose></frame>
      <frame name="f1_rpy_deg" attached_to="base"><pose degrees="true">0 0 0 0 0 90</pose></frame>
      <link name="arm"><pose relative_to="f1">2 0 0 0 0 0</pose></link>
      <frame name="f2"><pose relative_to="arm">0 0 0.5 0 0 0</pose></frame>
      <link name="tip"><pose relative_to="f2" rotation_format="quat_xyzw">0 1 0 0 0 0 1</pose></link>
      <joint name="j" type="revolute">
        <parent>base</parent><child>arm</child>
        <axis><xyz expressed_in="f1_rpy_deg">1 0 0</xyz></axis>
      </joint>
      <joint name="k" type="prismatic">
        <pose relative_to="base">0 0 0 0 0 0</pose>
        <parent>arm</parent><child>tip</child>
        <axis><xyz>0 0 1</xyz><limit><lower>-0.1</lower><upper>0.2</upper></limit></axis>
      </joint>
    </model>
    <model name="placed" placement_frame="corner">
      <pose>5 5 0 0 0 0</pose>
      <link name="body"/>
      <frame name="corner"><pose>1 1 0 0 0 0</pose></frame>
    </model>
  </world>
</sdf>
"""


def test_frames_relative_to_chains_degrees_quaternions_and_placement():
    world = parse_world(FRAMES_WORLD, "frames.sdf")
    m = world.models["m"]
    site = Transform.from_xyz_rpy(10, 0, 0, 0, 0, math.pi / 2)
    model = site @ Transform.from_xyz_rpy(1, 0, 0)
    np.testing.assert_allclose(m.pose.translation, (10, 1, 0), atol=1e-12)
    base = model @ Transform.from_xyz_rpy(0, 0, 1)
    np.testing.assert_allclose(m.links["base"].pose.translation, base.translation, atol=1e-12)
    # f1's yaw is 90 *radians* (no degrees attribute); f1_rpy_deg's is 90 degrees.
    f1 = base @ Transform.from_xyz_rpy(1, 0, 0, 0, 0, 90.0)
    np.testing.assert_allclose(m.frames["f1"].rotation, f1.rotation, atol=1e-12)
    deg = base @ Transform.from_xyz_rpy(0, 0, 0, 0, 0, math.pi / 2)
    np.testing.assert_allclose(m.frames["f1_rpy_deg"].rotation, deg.rotation, atol=1e-12)
    arm = f1 @ Transform.from_xyz_rpy(2, 0, 0)
    np.testing.assert_allclose(m.links["arm"].pose.translation, arm.translation, atol=1e-12)
    tip = arm @ Transform.from_xyz_rpy(0, 0, 0.5) @ Transform.from_xyz_rpy(0, 1, 0)
    np.testing.assert_allclose(m.links["tip"].pose.translation, tip.translation, atol=1e-12)
    # Joint j: frame = its child (arm); axis x of f1_rpy_deg in the world = the model's... rotated twice.
    np.testing.assert_allclose(m.joints["j"].pose.translation, arm.translation, atol=1e-12)
    np.testing.assert_allclose(m.joints["j"].axis, deg.rotation @ [1, 0, 0], atol=1e-12)
    # Joint k: pose relative to base; axis in the joint frame.
    np.testing.assert_allclose(m.joints["k"].pose.translation, base.translation, atol=1e-12)
    np.testing.assert_allclose(m.joints["k"].axis, base.rotation @ [0, 0, 1], atol=1e-12)
    assert (m.joints["k"].lower, m.joints["k"].upper) == (-0.1, 0.2)
    # placement_frame: the pose places "corner" at (5, 5), so the model origin is at (4, 4).
    np.testing.assert_allclose(world.models["placed"].pose.translation, (4, 4, 0), atol=1e-12)
    np.testing.assert_allclose(world.models["placed"].frames["corner"].translation, (5, 5, 0), atol=1e-12)


# --- errors name the element -------------------------------------------------------------------

def broken(old: str, new: str) -> str:
    text = world_sdf(Scenario(START, [20.0, 20.0], [[12.0, 3.0]]))
    assert old in text
    return text.replace(old, new, 1)


def test_unknown_frame_names_the_element():
    text = broken('<pose relative_to="__model__">0.5 0 0.4 0 0 0</pose>',
                  '<pose relative_to="nope">0.5 0 0.4 0 0 0</pose>')
    with pytest.raises(SdfError) as error:
        parse_world(text, "world.sdf")
    message = str(error.value)
    assert message.startswith("world.sdf: <model name='rover_blue'>/<link name='chassis'>/"
                              "<pose relative_to='nope'>: unknown frame 'nope' (line ")


@pytest.mark.parametrize("old, new, expected", [
    ('<pose relative_to="chassis">-0.5 0.6', '<pose relative_to="left_wheel">-0.5 0.6',
     "<link name='left_wheel'>/<pose relative_to='left_wheel'>: relative_to forms a cycle"),
    ("<mass>1.14395</mass>", "<mass>heavy</mass>",
     "<link name='chassis'>/<inertial>/<mass>: expected a number, got 'heavy'"),
    ("<ixx>0.095329</ixx>", "<ixx>-1</ixx>", "<link name='chassis'>/<inertial>: <inertia> is not physical"),
    ("<radius>0.2</radius>", "<radius>0</radius>", "<link name='caster'>/<visual name='visual'>/<geometry>/<sphere>/<radius>: must be > 0"),
    ('<link name="caster">', '<link name="chassis">', "the name 'chassis' is used twice"),
    ('<joint name="caster_wheel" type="ball">', '<joint name="caster_wheel" type="screw">',
     "<joint name='caster_wheel'>: joint type 'screw' is not supported"),
    ("<child>left_wheel</child>", "<child>hub</child>", "<joint name='left_wheel_joint'>: <child> names unknown frame 'hub'"),
    ('canonical_link="chassis"', 'canonical_link="body"', "canonical_link 'body' is not a link"),
    ("<box>\n", "<mesh>\n", "geometry <mesh> is not supported"),
    ('<xyz expressed_in="__model__">0 1 0</xyz>', '<xyz expressed_in="__model__">0 0 0</xyz>',
     "<axis>/<xyz expressed_in='__model__'>: the axis must not be zero"),
])
def test_invalid_world_errors_name_the_element(old, new, expected):
    text = broken(old, new)
    if "<mesh>" in new:  # keep the XML well formed
        text = text.replace("</box>", "</mesh>", 1)
    with pytest.raises(SdfError) as error:
        parse_world(text, "world.sdf")
    assert expected in str(error.value)
    assert str(error.value).startswith("world.sdf: ")


def test_malformed_xml_names_the_line():
    text = broken("</link>", "</lnk>")
    with pytest.raises(SdfError, match=r"world\.sdf:\d+: not well-formed XML.*line \d+"):
        parse_world(text, "world.sdf")


def test_include_and_old_versions_are_refused():
    with pytest.raises(SdfError, match="<include>.*not supported"):
        parse_world('<sdf version="1.9"><world name="w"><include><uri>model://x</uri></include></world></sdf>', "a.sdf")
    with pytest.raises(SdfError, match="1.6 predates"):
        parse_world('<sdf version="1.6"><world name="w"/></sdf>', "b.sdf")
    with pytest.raises(SdfError, match="expected <sdf>"):
        parse_world("<world/>", "c.sdf")


def test_plugin_parameter_errors_name_the_parameter():
    world = parse_world(broken("<wheel_radius>0.4</wheel_radius>", "<wheel_radius>big</wheel_radius>"), "w.sdf")
    drive = world.models["rover_blue"].plugin("DiffDrive")
    with pytest.raises(SdfError, match=r"<plugin name='gz::sim::systems::DiffDrive'>/<wheel_radius>: expected a number"):
        drive.number("wheel_radius")


# --- properties: composition against an independent rotation library ----------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

coordinate = st.floats(-10.0, 10.0, allow_nan=False, width=32)
angle = st.floats(-3.0, 3.0, allow_nan=False, width=32)
pose6 = st.tuples(coordinate, coordinate, coordinate, angle, angle, angle)


def _scipy(pose):
    x, y, z, roll, pitch, yaw = pose
    # SDFormat's rpy is extrinsic x, then y, then z: scipy's lower-case "xyz".
    return Rotation.from_euler("xyz", [roll, pitch, yaw]), np.array([x, y, z])


@settings(max_examples=40)
@given(model_pose=pose6, frame_pose=pose6, link_pose=pose6)
def test_chained_poses_match_an_independent_composition(model_pose, frame_pose, link_pose):
    text = f"""<sdf version="1.9"><world name="w"><model name="m">
      <pose>{' '.join(map(repr, model_pose))}</pose>
      <link name="base"/>
      <frame name="f" attached_to="base"><pose>{' '.join(map(repr, frame_pose))}</pose></frame>
      <link name="l"><pose relative_to="f">{' '.join(map(repr, link_pose))}</pose></link>
    </model></world></sdf>"""
    link = parse_world(text).models["m"].links["l"]
    rotation, translation = Rotation.identity(), np.zeros(3)
    for pose in (model_pose, frame_pose, link_pose):
        r, t = _scipy(pose)
        translation = translation + rotation.apply(t)
        rotation = rotation * r
    np.testing.assert_allclose(link.pose.translation, translation, atol=1e-9)
    np.testing.assert_allclose(link.pose.rotation, rotation.as_matrix(), atol=1e-9)
    # and the quaternion MuJoCo gets describes the same rotation
    w, x, y, z = link.pose.quaternion_wxyz()
    np.testing.assert_allclose(Rotation.from_quat([x, y, z, w]).as_matrix(), rotation.as_matrix(), atol=1e-9)

"""Robot programs: the trajectory CSV (parsing, units, resampling and every error
class) and ROS / MoveIt JointTrajectory documents."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from cadlink.entities import SceneError
from cadlink.trajectory import JointSpec, load_trajectory

JOINTS = [JointSpec("/World/Robot/joints/shoulder", -180, 180),
          JointSpec("/World/Robot/joints/elbow", -90, 90)]


def write(tmp_path, text):
    p = tmp_path / "traj.csv"
    p.write_text(text)
    return p


def test_parses_names_and_paths_in_any_order(tmp_path):
    p = write(tmp_path, "time,elbow,/World/Robot/joints/shoulder\n0,0,10\n1,45,20\n3,90,40\n")
    t = load_trajectory(p, JOINTS)
    np.testing.assert_array_equal(t.times, [0, 1, 3])
    np.testing.assert_array_equal(t.values, [[10, 0], [20, 45], [40, 90]])
    assert t.joints == tuple(j.path for j in JOINTS)


def test_linear_resampling_keeps_waypoints(tmp_path):
    t = load_trajectory(write(tmp_path, "time,shoulder,elbow\n0,0,0\n1,10,-20\n2.5,40,10\n"),
                        JOINTS)
    s = t.sample(0.4)
    assert set(t.times) <= set(s.times)
    np.testing.assert_allclose(np.diff(s.times).max(), 0.4)
    np.testing.assert_allclose(s.values[:, 0], np.interp(s.times, t.times, t.values[:, 0]))
    i = int(np.flatnonzero(np.isclose(s.times, 0.4))[0])
    np.testing.assert_allclose(s.values[i], [4.0, -8.0])
    assert t.sample(None) is t


@pytest.mark.parametrize("text, words", [
    ("time,shoulder,wrist\n0,0,0\n", ["unknown joint", "wrist"]),
    ("time,shoulder\n0,0\n", ["no column", "elbow"]),
    ("time,shoulder,elbow\n0,0,0\n1,1,1\n1,2,2\n", ["times must increase", "1"]),
    ("time,shoulder,elbow\n0,0,0\n2,0,95\n", ["elbow", "time 2", "upper limit 90"]),
    ("time,shoulder,elbow\n0,-181,0\n", ["shoulder", "time 0", "lower limit -180"]),
    ("t,shoulder,elbow\n0,0,0\n", ["time"]),
    ("time,shoulder,elbow\n0,zero,0\n", ["not a number"]),
    ("time,shoulder,elbow,elbow\n0,0,0,0\n", ["more than one column"]),
    ("time,shoulder,elbow\n", ["no waypoints"]),
])
def test_errors_name_the_joint_and_the_time(tmp_path, text, words):
    with pytest.raises(SceneError) as err:
        load_trajectory(write(tmp_path, text), JOINTS)
    msg = str(err.value)
    assert str(tmp_path / "traj.csv") in msg
    for w in words:
        assert w in msg


def test_missing_file(tmp_path):
    with pytest.raises(SceneError) as err:
        load_trajectory(tmp_path / "nope.csv", JOINTS)
    assert err.value.file.endswith("nope.csv")


def test_bad_dt(tmp_path):
    t = load_trajectory(write(tmp_path, "time,shoulder,elbow\n0,0,0\n1,1,1\n"), JOINTS)
    with pytest.raises(SceneError):
        t.sample(0.0)


# --- units: --angles, header suffixes, prismatic lengths -----------------------------------

SLIDE = JointSpec("/World/Robot/joints/slide", 0.0, 500.0, "prismatic")   # stage units: mm


def test_angles_rad_and_header_suffixes_convert_to_degrees(tmp_path):
    p = write(tmp_path, f"time,shoulder,elbow\n0,0,0\n1,{np.pi / 2!r},{-np.pi / 4!r}\n")
    t = load_trajectory(p, JOINTS, angles="rad")
    np.testing.assert_allclose(t.values, [[0, 0], [90, -45]])
    assert t.units == ("rad", "rad")
    # degrees stay the default, and a suffix overrides --angles either way
    assert load_trajectory(write(tmp_path, "time,shoulder,elbow\n0,10,20\n"), JOINTS).units \
        == ("deg", "deg")
    p = write(tmp_path, f"time,shoulder[rad],elbow [deg]\n0,{np.pi!r},45\n")
    for angles in (None, "deg", "rad"):
        t = load_trajectory(p, JOINTS, angles=angles)
        np.testing.assert_allclose(t.values, [[180, 45]])
        assert t.units == ("rad", "deg")
    assert load_trajectory(write(tmp_path, "time[s],shoulder,elbow\n0,1,2\n"), JOINTS).units \
        == ("deg", "deg")


def test_prismatic_lengths_in_stage_units_metres_or_millimetres(tmp_path):
    joints = [*JOINTS, SLIDE]
    mm = 0.001                                   # metersPerUnit of a millimetre stage
    for column, value, units in (("slide", "250", "stage"), ("slide[m]", "0.25", "m"),
                                 ("slide[mm]", "250", "mm"), ("slide[cm]", "25", "cm")):
        t = load_trajectory(write(tmp_path, f"time,shoulder,elbow,{column}\n0,0,0,{value}\n"),
                            joints, angles="rad", meters_per_unit=mm)
        np.testing.assert_allclose(t.values[0, 2], 250.0)
        assert t.units[2] == units


@pytest.mark.parametrize("column, words", [
    ("slide[rad]", ["slide[rad]", "[rad] is not a unit of a prismatic joint", "[mm]"]),
    ("slide[deg]", ["slide[deg]", "prismatic"]),
    ("shoulder[mm]", ["shoulder[mm]", "[mm] is not a unit of a revolute joint", "[rad]"]),
    ("shoulder[degrees]", ["shoulder[degrees]", "[degrees]"]),
])
def test_a_unit_of_the_wrong_kind_names_the_column(tmp_path, column, words):
    joints = [*JOINTS, SLIDE]
    others = ",".join(c for c in ("shoulder", "elbow", "slide") if c != column.split("[")[0])
    with pytest.raises(SceneError) as err:
        load_trajectory(write(tmp_path, f"time,{others},{column}\n0,0,0,0\n"), joints)
    for w in words:
        assert w in str(err.value)


def test_limits_are_checked_after_the_conversion(tmp_path):
    # 3.2 rad is 183.3 degrees: beyond the shoulder's 180 (3.2 < 180 unconverted)
    with pytest.raises(SceneError) as err:
        load_trajectory(write(tmp_path, "time,shoulder,elbow\n0,0,0\n1,3.2,0\n"), JOINTS,
                        angles="rad")
    msg = str(err.value)
    assert "shoulder" in msg and "3.2 rad (183.346 deg)" in msg and "upper limit 180" in msg
    assert err.value.attribute == "physics:upperLimit"
    # exactly on the limit after a rounding conversion is on it
    t = load_trajectory(write(tmp_path, f"time,shoulder,elbow\n0,{-np.pi!r},{np.pi / 2!r}\n"),
                        JOINTS, angles="rad")
    np.testing.assert_allclose(t.values, [[-180, 90]])
    # 0.6 m is 600 mm on a millimetre stage: above the slide's 500
    with pytest.raises(SceneError, match=r"0.6 m \(600 stage units\).*upper limit 500"):
        load_trajectory(write(tmp_path, "time,shoulder,elbow,slide[m]\n0,0,0,0.6\n"),
                        [*JOINTS, SLIDE], meters_per_unit=0.001)


def test_bad_angles_setting(tmp_path):
    with pytest.raises(SceneError, match="'deg' or 'rad'"):
        load_trajectory(write(tmp_path, "time,shoulder,elbow\n0,0,0\n"), JOINTS,
                        angles="degrees")


# --- ROS / MoveIt JointTrajectory ----------------------------------------------------------

def joint_trajectory(points, names=("shoulder", "elbow")) -> dict:
    return {"joint_names": list(names), "points": points}


def dump(tmp_path, doc, suffix) -> Path:
    p = tmp_path / f"traj{suffix}"
    p.write_text(json.dumps(doc) if suffix == ".json" else yaml.safe_dump(doc))
    return p


@pytest.mark.parametrize("suffix", [".json", ".yaml", ".yml"])
@pytest.mark.parametrize("stamp", [
    lambda s: s,                                                  # plain seconds
    lambda s: {"sec": int(s), "nanosec": round((s % 1) * 1e9)},   # ROS 2
    lambda s: {"secs": int(s), "nsecs": round((s % 1) * 1e9)},    # ROS 1
])
@pytest.mark.parametrize("nest", [
    lambda m: m,
    lambda m: {"joint_trajectory": m, "multi_dof_joint_trajectory": {}},   # RobotTrajectory
    lambda m: {"trajectory": [{"joint_trajectory": m}]},                   # DisplayTrajectory
])
def test_joint_trajectory_radians_and_times(tmp_path, suffix, stamp, nest):
    points = [{"positions": [0.0, 0.0], "velocities": [0, 0], "time_from_start": stamp(0.0)},
              {"positions": [-np.pi / 2, np.pi / 4], "time_from_start": stamp(1.5)},
              {"positions": [np.pi / 2, 0.1], "time_from_start": stamp(2.25)}]
    doc = nest(joint_trajectory(points, ("elbow", "/World/Robot/joints/shoulder")))
    t = load_trajectory(dump(tmp_path, doc, suffix), JOINTS)
    np.testing.assert_allclose(t.times, [0, 1.5, 2.25])
    np.testing.assert_allclose(t.values, [[0, 0], [45, -90], [np.degrees(0.1), 90]])
    assert t.units == ("rad", "rad") and t.joints == tuple(j.path for j in JOINTS)


def test_joint_trajectory_prismatic_metres_to_stage_units(tmp_path):
    doc = joint_trajectory([{"positions": [0, 0, 0.125], "time_from_start": 0}],
                           ("shoulder", "elbow", "slide"))
    t = load_trajectory(dump(tmp_path, doc, ".json"), [*JOINTS, SLIDE], meters_per_unit=0.001)
    np.testing.assert_allclose(t.values, [[0, 0, 125]])
    assert t.units == ("rad", "rad", "m")


def test_rostopic_echo_yaml_with_a_document_separator(tmp_path):
    p = tmp_path / "echo.yaml"
    p.write_text("joint_trajectory:\n  header:\n    frame_id: world\n"
                 "  joint_names: [shoulder, elbow]\n  points:\n"
                 "    - positions: [0.0, 0.0]\n      time_from_start: {secs: 0, nsecs: 0}\n"
                 "    - positions: [0.5, -0.5]\n"
                 "      time_from_start: {secs: 1, nsecs: 500000000}\n---\n")
    t = load_trajectory(p, JOINTS)
    np.testing.assert_allclose(t.times, [0, 1.5])
    np.testing.assert_allclose(t.values[1], np.degrees([0.5, -0.5]))


GOOD = [{"positions": [0.0, 0.0], "time_from_start": 0},
        {"positions": [0.1, 0.1], "time_from_start": 1}]


@pytest.mark.parametrize("doc, words", [
    (joint_trajectory([*GOOD, {"positions": [0.1, 0.2, 0.3], "time_from_start": 2}]),
     ["points[2].positions", "3 values for 2 joints"]),
    ({"joint_trajectory": joint_trajectory([{"positions": [0, 0]}])},
     ["joint_trajectory.points[0].time_from_start", "seconds"]),
    (joint_trajectory([{"positions": [0, 0], "time_from_start": {"sec": 1, "nsec": 0}}]),
     ["points[0].time_from_start", "{sec, nanosec}"]),
    (joint_trajectory([{"positions": [0, "x"], "time_from_start": 0}]),
     ["points[0].positions", "finite numbers"]),
    (joint_trajectory([{"time_from_start": 0}]), ["points[0].positions"]),
    (joint_trajectory([]), ["points", "non-empty"]),
    (joint_trajectory(GOOD, ("shoulder", "wrist")), ["joint_names", "unknown joint", "wrist"]),
    (joint_trajectory(GOOD, ("shoulder", "shoulder")), ["more than one joint_names entry"]),
    (joint_trajectory(GOOD[:1], ("shoulder",)) | {"points": [{"positions": [0],
                                                             "time_from_start": 0}]},
     ["no joint_names entry", "elbow"]),
    (joint_trajectory([GOOD[1], GOOD[0]]), ["times must increase"]),
    (joint_trajectory([{"positions": [3.2, 0], "time_from_start": 0}]),
     ["shoulder", "3.2 rad (183.346 deg)", "upper limit 180"]),
    ({"trajectory": [{"joint_trajectory": {}}, {"joint_trajectory": {}}]},
     ["trajectory", "2 trajectories"]),
    ({"positions": [1, 2]}, ["not a JointTrajectory", "joint_names"]),
])
def test_joint_trajectory_errors_name_the_file_and_the_key(tmp_path, doc, words):
    for suffix in (".json", ".yaml"):
        with pytest.raises(SceneError) as err:
            load_trajectory(dump(tmp_path, doc, suffix), JOINTS)
        msg = str(err.value)
        assert str(tmp_path / f"traj{suffix}") in msg
        for w in words:
            assert w in msg, (suffix, msg)


def test_joint_trajectory_unreadable_documents(tmp_path):
    for suffix, text in ((".json", "{joint_names: ["), (".yaml", "a: [1, 2\n"),
                         (".yaml", "a: 1\n---\nb: 2\n")):
        p = tmp_path / f"bad{suffix}"
        p.write_text(text)
        with pytest.raises(SceneError) as err:
            load_trajectory(p, JOINTS)
        assert str(p) in str(err.value)
    with pytest.raises(SceneError, match="radians"):
        load_trajectory(dump(tmp_path, joint_trajectory(GOOD), ".json"), JOINTS, angles="deg")

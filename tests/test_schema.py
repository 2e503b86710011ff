"""The shipped JSON Schema of the reports: every kind validates, broken ones do not."""

from __future__ import annotations

import copy
import json
import math

import pytest
from conftest import reports_written
from jsonschema import Draft202012Validator

from cadlink.batch import Job, batch_report, run_batch
from cadlink.bundled import sample_path
from cadlink.checking import check
from cadlink.crossvalidation import crossval, crossval_report
from cadlink.detector import CollisionRequest
from cadlink.planning import plan, plan_report
from cadlink.program import joint_specs, load_program
from cadlink.report import report
from cadlink.scene import load_scene
from cadlink.schema import REPORT_KINDS, ReportError, report_kind, report_schema, validate_report
from cadlink.trajectory import load_trajectory


def as_read(obj) -> dict:
    """A report as a reader gets it back from its file."""
    return json.loads(json.dumps(obj))


@pytest.fixture(scope="module")
def die_set():
    return load_scene(sample_path("die_set.usda"))


@pytest.fixture(scope="module")
def check_report(die_set):
    return as_read(report(check(die_set, [None], CollisionRequest(margin=0.02), progress=False)))


@pytest.fixture(scope="module")
def plan_reports():
    scene = load_scene(sample_path("robot_cell.usda"))
    kin = scene.kinematics()
    traj = load_trajectory(sample_path("robot_cell.csv"), joint_specs(kin))
    run = plan(load_program(scene, traj), progress=False)
    return as_read(plan_report(run, str(sample_path("robot_cell.csv"))))


@pytest.fixture(scope="module")
def crossval_report_(die_set):
    return as_read(crossval_report(crossval(die_set, [0.05], progress=False)))


@pytest.fixture(scope="module")
def batch_report_(tmp_path_factory):
    out = tmp_path_factory.mktemp("batch")
    jobs = [Job("cell", str(sample_path("robot_cell.usda")), str(sample_path("robot_cell.csv"))),
            Job("broken", str(out / "missing.usda"), str(sample_path("robot_cell.csv")))]
    results = run_batch(jobs, out, workers=1, chunk=3)
    return as_read(batch_report("jobs.csv", "local", results)), out


def test_the_schema_is_a_valid_draft_2020_12_schema():
    schema = report_schema()
    Draft202012Validator.check_schema(schema)
    assert {f"{k}_report" for k in REPORT_KINDS} <= set(schema["$defs"])
    assert report_schema() is not report_schema()         # callers may change their copy


def test_each_kind_of_report_validates(check_report, plan_reports, crossval_report_,
                                       batch_report_):
    batch, out = batch_report_
    rep = {"check": check_report, "plan": plan_reports, "crossval": crossval_report_,
           "batch": batch}
    for kind, r in rep.items():
        assert r["command"] == kind == report_kind(r)
        validate_report(r)
        # the schema's own oneOf, as any validator reads it, agrees
        Draft202012Validator(report_schema()).validate(r)
    # the fields the samples exercise are really there
    assert any("distance" in p for f in check_report["frames"] for p in f["pairs"])
    assert plan_reports["plan"]["colliding_pairs"]
    assert plan_reports["plan"]["angles"] == "deg"
    assert set(plan_reports["plan"]["units"]) == set(plan_reports["plan"]["joints"])
    assert [j["status"] for j in batch["jobs"]] == ["ok", "error"]
    # each job's own report is a plan report
    validate_report(json.loads((out / "cell.json").read_text()))


def test_a_report_is_exactly_one_kind(check_report, plan_reports):
    other = dict(plan_reports, command="check")       # a plan report claiming to be a check
    with pytest.raises(ReportError):
        validate_report(other)
    errors = list(Draft202012Validator(report_schema()).iter_errors(other))
    assert errors


def _first_pair(rep: dict) -> dict:
    return next(p for f in rep["frames"] for p in f["pairs"])


BREAKS = {
    "nan": (lambda r: _first_pair(r).__setitem__("distance", math.nan),
            "$.frames[0].pairs[0].distance"),
    "infinity": (lambda r: r.__setitem__("scale", math.inf), "$.scale"),
    "missing field": (lambda r: r["summary"].pop("pairs_checked"), "$.summary"),
    "unknown field": (lambda r: _first_pair(r).__setitem__("verdict", "free"),
                      "$.frames[0].pairs[0]"),
    "unknown top-level field": (lambda r: r.__setitem__("extra", 1), "$"),
    "wrong type": (lambda r: r["summary"].__setitem__("frames", "1"), "$.summary.frames"),
    "free pair with a kind": (lambda r: _first_pair(r).__setitem__("kind", "surface"),
                              "$.frames[0].pairs[0].kind"),
    "negative count": (lambda r: r["summary"].__setitem__("pairs_culled", -1),
                       "$.summary.pairs_culled"),
    "point of two numbers": (lambda r: r["frames"][0]["pairs"][0]["witness"][0].pop(),
                             "$.frames[0].pairs[0].witness"),
    "no command": (lambda r: r.pop("command"), "$.command"),
}


@pytest.mark.parametrize("name", sorted(BREAKS))
def test_a_broken_check_report_is_rejected_naming_the_path(check_report, name):
    broken = copy.deepcopy(check_report)
    validate_report(broken)                           # intact, it validates
    change, path = BREAKS[name]
    change(broken)
    with pytest.raises(ReportError) as info:
        validate_report(broken)
    assert info.value.path.startswith(path), str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("change", [
    lambda r: r["plan"].pop("closest_calls"),
    lambda r: r["frames"][0].pop("joints"),
    lambda r: r["plan"]["colliding_pairs"][0].__setitem__("kinds", ["grazing"]),
    lambda r: r["plan"].pop("angles"),
    lambda r: r["plan"].__setitem__("angles", "degrees"),
    lambda r: r["plan"]["units"].__setitem__("/World/Robot/Joints/Joint1", "inch"),
])
def test_a_broken_plan_report_is_rejected(plan_reports, change):
    broken = copy.deepcopy(plan_reports)
    change(broken)
    with pytest.raises(ReportError):
        validate_report(broken)


@pytest.mark.parametrize("change", [
    lambda r: _first_pair(r)["mesh"][0].__setitem__("class", "maybe"),
    lambda r: _first_pair(r).pop("exact"),
    lambda r: r["summary"].pop("agree_at_finest"),
    lambda r: r.__setitem__("tolerances", []),
])
def test_a_broken_crossval_report_is_rejected(crossval_report_, change):
    broken = copy.deepcopy(crossval_report_)
    validate_report(broken)
    change(broken)
    with pytest.raises(ReportError):
        validate_report(broken)


def test_a_broken_batch_report_is_rejected(batch_report_):
    broken = copy.deepcopy(batch_report_[0])
    broken["jobs"][1]["status"] = "ok"                # an ok job with an error and no report
    with pytest.raises(ReportError, match=r"\$\.jobs\[1\]"):
        validate_report(broken)


def test_incomplete_input_fields_are_part_of_the_contract(check_report):
    rep = copy.deepcopy(check_report)
    rep["incomplete"] = [{"path": "/World/Odd", "what": "solid", "why": "not exact"}]
    rep["summary"]["incomplete"] = 1
    _first_pair(rep)["complete"] = False
    validate_report(rep)
    rep["incomplete"][0]["when"] = 0.0
    with pytest.raises(ReportError, match=r"\$\.incomplete\[0\]"):
        validate_report(rep)


def test_the_suite_check_sees_a_broken_report_file(tmp_path, check_report):
    broken = copy.deepcopy(check_report)
    _first_pair(broken)["colliding"] = "yes"
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    (tmp_path / "other.json").write_text(json.dumps({"frames": "not ours"}))
    (tmp_path / "corrupt.json").write_text("{not json")
    found = reports_written(tmp_path)
    assert [p.name for p, _ in found] == ["broken.json"]
    with pytest.raises(ReportError, match="colliding"):
        validate_report(found[0][1])
    (tmp_path / "broken.json").unlink()       # the suite-wide check then has nothing to flag

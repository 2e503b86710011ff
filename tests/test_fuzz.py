"""A fuzzer of the command line (issue 15): generated stages — valid and
broken attribute values and types, transforms, composition arcs,
collision semantics — generated trajectories and generated argument lists.

Properties, whatever the input: the exit status is 0, 1 or 2 (an exit 3 is
an internal error: a finding), no traceback is printed, an exit 2 writes
nothing, and no source changes. ``CADLINK_FUZZ_EXAMPLES`` runs more
examples than CI's bounded, derandomized run."""

from __future__ import annotations

import contextlib
import io
import math
import os
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cadlink.bundled import sample_path
from cadlink.cli import main

EXAMPLES = int(os.environ.get("CADLINK_FUZZ_EXAMPLES", "40"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize="CADLINK_FUZZ_EXAMPLES"
                not in os.environ, suppress_health_check=[HealthCheck.too_slow])

#: attribute values: good, degenerate, huge, non-finite and of the wrong type
NUMBERS = st.sampled_from([1.0, 0.5, 2.0, 1.5, 0.25, 3.0, 0.0, -1.0, 1e20, 1e-20, math.nan,
                           math.inf, 7, "0.5", True])


def _rare(draw, k: int) -> bool:
    """True about once in ``k`` draws: a middle value of a range (hypothesis'
    choices lean to the ends of one, which would make the hostile branch
    the common one)."""
    return draw(st.integers(0, 8 * k - 1)) % k == k // 2


def _value(v) -> tuple[str, str]:
    """A USD type and literal for a Python value."""
    if isinstance(v, bool):
        return "bool", "true" if v else "false"
    if isinstance(v, str):
        return "string", f'"{v}"'
    if isinstance(v, int):
        return "int", str(v)
    return "double", "nan" if math.isnan(v) else ("inf" if v == math.inf else repr(v))


def _attr(name: str, v, prefix: str = "") -> str:
    kind, text = _value(v)
    return f"    {prefix}{kind} {name} = {text}\n"


def _vec(v) -> str:
    """A tuple literal (its entries numbers: a tuple holds no string)."""
    return "(" + ", ".join(_value(float(x) if isinstance(x, bool | str) else x)[1]
                           for x in v) + ")"


XYZ = st.tuples(NUMBERS, NUMBERS, NUMBERS)


@st.composite
def xform(draw) -> str:
    ops, order = "", []
    if draw(st.booleans()):
        t = draw(st.tuples(*[st.sampled_from([0.0, 1.5, -3.0, 0.75])] * 3))
        if _rare(draw, 8):
            t = (draw(st.sampled_from([1e9, math.nan, math.inf])), *t[1:])
        ops += f"    double3 xformOp:translate = {_vec(t)}\n"
        order.append("xformOp:translate")
    if draw(st.booleans()):
        r = draw(st.tuples(*[st.sampled_from([0.0, 30.0, 90.0, -45.0])] * 3))
        if _rare(draw, 8):
            r = (1e12, *r[1:])
        ops += f"    float3 xformOp:rotateXYZ = {_vec(r)}\n"
        order.append("xformOp:rotateXYZ")
    if draw(st.booleans()):
        k = draw(st.sampled_from([1.0, 2.0, 0.5, 1e-3]))
        s = (draw(st.tuples(*[st.sampled_from([1.0, 2.0, 0.5, 0.0, -1.0])] * 3))
             if _rare(draw, 3) else (k, k, k))
        ops += f"    double3 xformOp:scale = {_vec(s)}\n"
        order.append("xformOp:scale")
    if order:
        ops += f"    uniform token[] xformOpOrder = [{', '.join(map(repr, order))}]\n"
    return ops


@st.composite
def gprim(draw, name: str) -> str:
    kind = draw(st.sampled_from(["Sphere", "Cube", "Cylinder", "Cone", "Capsule", "Mesh"]))
    body = draw(xform())
    for attr in {"Sphere": ["radius"], "Cube": ["size"], "Mesh": []}.get(
            kind, ["radius", "height"]):
        if draw(st.booleans()):
            body += _attr(attr, draw(NUMBERS))
    if kind in ("Cylinder", "Cone", "Capsule") and draw(st.booleans()):
        body += f'    uniform token axis = "{draw(st.sampled_from(["X", "Y", "Z", "W"]))}"\n'
    if _rare(draw, 5):
        body += f'    uniform token purpose = "{draw(st.sampled_from(["render", "guide"]))}"\n'
    api = ' (\n    prepend apiSchemas = ["PhysicsCollisionAPI"]\n)' if _rare(draw, 4) else ""
    return f'def {kind} "{name}"{api}\n{{\n{body}}}\n'


@st.composite
def cadlink_solid(draw, name: str) -> str:
    surface = draw(st.sampled_from(["sphere", "plane", "cylinder", "torus", "nonsense"]))
    ent = f'    uniform token cadlink:surface = "{surface}"\n'
    for attr in {"sphere": ["radius"], "cylinder": ["radius"],
                 "torus": ["majorRadius", "minorRadius"]}.get(surface, []):
        if not _rare(draw, 6):
            ent += _attr(f"cadlink:{attr}", draw(NUMBERS))
    if surface in ("plane", "cylinder") or _rare(draw, 4):
        lo, hi = draw(NUMBERS), draw(NUMBERS)
        ent += f"    double2 cadlink:uRange = {_vec((lo, hi))}\n"
        ent += f"    double2 cadlink:vRange = {_vec((draw(NUMBERS), draw(NUMBERS)))}\n"
    if _rare(draw, 5):
        ent += f'    uniform token cadlink:sign = "{draw(st.sampled_from(["negative", "odd"]))}"\n'
    closed = (_attr("cadlink:closed", draw(st.sampled_from([True, False, 1.0])))
              if _rare(draw, 5) else "")
    return (f'def Xform "{name}"\n{{\n    uniform token cadlink:role = "solid"\n{closed}'
            f'{draw(xform())}    def Xform "skin"\n    {{\n{ent}    }}\n}}\n')


ARCS = st.sampled_from(["", "subLayers = [@other.usda@]", "subLayers = [@missing.usda@]",
                        "subLayers = [@scene.usda@]", 'defaultPrim = "P0"',
                        'defaultPrim = "Nope"', "metersPerUnit = 0.001",
                        "metersPerUnit = 0", 'upAxis = "Q"', "timeCodesPerSecond = 0"])


@st.composite
def stage(draw) -> str:
    head = "\n".join(draw(st.lists(ARCS, min_size=1, max_size=2, unique=True))
                     if _rare(draw, 3) else [])
    prims = []
    for i in range(draw(st.sampled_from([0, 1, 2, 2, 3, 3, 4]))):
        make = draw(st.sampled_from([gprim, cadlink_solid]))
        prims.append(draw(make(f"P{i}")))
    if _rare(draw, 5):
        target = draw(st.sampled_from(["@other.usda@", "@missing.usda@", "@other.usda@</Nope>",
                                       "@scene.usda@</R>"]))
        prims.append(f'def Xform "R" (\n    references = {target}\n)\n{{\n}}\n')
    return f"#usda 1.0\n(\n{head}\n)\n" + "".join(prims)


OTHER = '#usda 1.0\n(\n    defaultPrim = "O"\n)\ndef Sphere "O"\n{\n    double radius = 0.5\n}\n'


def _options(draw, frames: bool) -> list[str]:
    out = []
    # mostly good values, so that most examples reach the geometry
    for flag, good, bad in [("--time", ["0", "1.5", "-2"], ["nan", "-inf", "x"]),
                            ("--margin", ["0.01", "0.5", "1e3"], ["0", "-1", "1e300", "nan"]),
                            ("--tolerance", ["1e-6", "1e-3"], ["1", "1e300", "0"]),
                            ("--tolerance-abs", ["1e-3", "1e-12"], ["0", "inf"])]:
        if _rare(draw, 4):
            out += [flag, draw(st.sampled_from(bad if _rare(draw, 5) else good))]
    if "--time" not in out and frames and _rare(draw, 5):
        out += ["--frames", draw(st.sampled_from(["0:1:0.5", "0:2:1", "0:1e9:1e-9", "1:0:1",
                                                  "a:b:c"]))]
    elif "--time" not in out and _rare(draw, 6):
        out.append("--all-times")
    return out


@st.composite
def check_args(draw) -> list[str]:
    args = ["check", "scene.usda", *_options(draw, frames=True)]
    for flag, good, bad in [("--json", ["out.json", "-"], ["scene.usda", "out.usda",
                                                           "nodir/o.json"]),
                            ("--out", ["out.usda"], ["out.json", "scene.usda", "other.usda"])]:
        if draw(st.booleans()):
            args += [flag, draw(st.sampled_from(bad if _rare(draw, 5) else good))]
    if _rare(draw, 4):
        args.append("--allow-incomplete")
    return args


def _run(folder: Path, argv: list[str]) -> tuple[int, str]:
    """``cadlink`` in ``folder``: its exit status and standard error."""
    err, out = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                status = main([*argv, "--no-progress"])
            except SystemExit as exc:         # argparse: a usage error
                status = exc.code
    finally:
        os.chdir(cwd)
    return status, err.getvalue()


def _contents(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def _holds(folder: Path, argv: list[str]) -> None:
    before = _contents(folder)
    status, err = _run(folder, argv)
    assert status in (0, 1, 2), (status, argv, err)
    assert "Traceback" not in err and "internal error" not in err, (argv, err)
    after = _contents(folder)
    assert {k: v for k, v in after.items() if k in before} == before, "a source changed"
    if status == 2:
        assert after.keys() == before.keys(), (argv, err, sorted(after))
        assert err.strip(), "an exit 2 says why"


@FUZZ
@given(text=stage(), argv=check_args())
def test_check_on_generated_stages(text, argv):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "scene.usda").write_text(text)
        (folder / "other.usda").write_text(OTHER)
        _holds(folder, argv)


JOINTS = [f"Joint{k}" for k in range(1, 7)]
ANGLE = st.sampled_from(["0", "10", "-30", "45.5", "90"])
HOSTILE = st.sampled_from(["nan", "inf", "1e308", "-400000", "y", ""])
TIME = st.sampled_from(["0.5", "1", "2.5", "4"])


@st.composite
def program(draw) -> str:
    """A CSV program of the bundled cell's six joints: mostly good rows,
    now and then a hostile cell, header or time."""
    suffix = draw(st.sampled_from(["", "[deg]", "[rad]"]))
    names = [j + suffix for j in JOINTS]
    if _rare(draw, 6):
        names[draw(st.sampled_from(range(6)))] = draw(st.sampled_from(["Nope", "Joint1", ""]))
    lines = [",".join(["time" if not _rare(draw, 10) else "t", *names])]
    t = 0.0
    for _ in range(0 if _rare(draw, 10) else draw(st.sampled_from([1, 2, 3, 4]))):
        t += float(draw(TIME))
        cells = [repr(t) if not _rare(draw, 10) else draw(st.sampled_from(["1e300", "nan",
                                                                            "-1", "x"]))]
        cells += [draw(HOSTILE) if _rare(draw, 40) else draw(ANGLE) for _ in JOINTS]
        lines.append(",".join(cells[:len(cells) - _rare(draw, 15)]))
    return "\n".join(lines) + "\n"


@st.composite
def plan_args(draw) -> list[str]:
    args = ["plan", "cell.usda", "--trajectory", "program.csv"]
    for flag, good, bad in [("--dt", ["0.5", "1"], ["1e-9", "nan", "0"]),
                            ("--angles", ["deg", "rad"], ["grad"]),
                            ("--margin", ["0.01"], ["-1"]),
                            ("--json", ["out.json", "-"], ["cell.usda", "program.csv"]),
                            ("--out", ["out.usda"], ["cell.usda", "out.json"])]:
        if _rare(draw, 3):
            args += [flag, draw(st.sampled_from(bad if _rare(draw, 5) else good))]
    return args


@FUZZ
@given(text=program(), argv=plan_args())
def test_plan_on_generated_trajectories(text, argv):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "cell.usda").write_bytes(Path(sample_path("robot_cell.usda")).read_bytes())
        (folder / "program.csv").write_text(text)
        _holds(folder, argv)

"""The bundled samples (installed with the package) and the command line."""

import numpy as np
import pytest
from pxr import Usd

from cadlink.cli import main
from entities import make_entity
from samples import sample_names, sample_path
from samples.make_shapes import build
from samples.shapes import sample_solids


def test_samples_are_installed_data():
    assert "shapes.usda" in sample_names()
    assert sample_path("shapes.usda").is_file()
    with pytest.raises(FileNotFoundError, match=r"shapes\.usda"):
        sample_path("nope.usda")


def test_committed_sample_is_current():
    stage = build()
    assert sample_path("shapes.usda").read_text() == stage.GetRootLayer().ExportToString()


def _read_entity(prim, hosts):
    attrs = {}
    for a in prim.GetAttributes():
        name = a.GetName()
        if name.startswith("cadlink:"):
            v = a.Get()
            attrs[name[len("cadlink:"):]] = np.array(v).tolist() if hasattr(v, "__len__") and \
                not isinstance(v, str) else v
    host = None
    rel = prim.GetRelationship("cadlink:host")
    if rel:
        host = hosts[str(rel.GetTargets()[0])]
    return make_entity(str(prim.GetPath()), attrs, host=host)


def test_sample_stage_describes_the_same_entities():
    """Entities read back from the USD text equal the Python-built ones."""
    stage = Usd.Stage.Open(str(sample_path("shapes.usda")))
    for solid, _ in sample_solids():
        prim = stage.GetPrimAtPath(solid.name)
        assert prim.GetAttribute("cadlink:role").Get() == "solid"
        kids = [p for p in prim.GetChildren() if p.HasAttribute("cadlink:surface")]
        assert len(kids) == len(solid.entities)
        read = {}
        for p in kids:                       # hosts come before their holes
            read[str(p.GetPath())] = _read_entity(p, read)
        for e in solid.entities:
            r = read[e.name]
            assert r.surface == e.surface and r.sign == e.sign
            np.testing.assert_allclose(r.rect, e.rect)
            uv = np.random.default_rng(0).uniform(r.rect[::2], r.rect[1::2], (200, 2))
            np.testing.assert_array_equal(r.contains(uv), e.contains(uv))


def test_describe_runs_on_the_bundled_solids(capsys):
    assert main(["describe", "--tolerance", "1e-2"]) == 0
    out = capsys.readouterr().out
    for solid, _ in sample_solids():
        assert solid.name.rsplit("/", 1)[-1] in out
    assert " NO " not in out


@pytest.mark.parametrize("bad", ["0", "-1", "nan", "fine"])
def test_describe_rejects_bad_tolerance(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["describe", "--tolerance", bad])
    assert exc.value.code == 2
    assert "tolerance" in capsys.readouterr().err

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dgn_ros.core.config import EKGConfig
from dgn_ros.core.ekg import EKGFormatError, ExternalKnowledgeGraph, normalise_columns_to_rows
from dgn_ros.core.ekg_builder import build_ekg, main, relation_weights
from dgn_ros.core.vocabulary import COCO_TO_THOR


def _obj(t, oid, c, s, parents=None):
    return {"objectType": t, "objectId": oid, "parentReceptacles": parents,
            "axisAlignedBoundingBox": {"center": dict(zip("xyz", c)), "size": dict(zip("xyz", s))}}


def test_relation_weights_hand_computed():
    # Book on a Shelf (touching, receptacle), Pen 0.5 m from the book's box, Chair 3 m away.
    room = [_obj("Shelf", "S", (0, 1, 0), (1, 0.1, 0.4)),
            _obj("Book", "B", (0, 1.1, 0), (0.2, 0.1, 0.2), ["S"]),
            _obj("Pen", "P", (0.6, 1.1, 0), (0.0, 0.1, 0.0)),
            _obj("Chair", "C", (3.5, 0.5, 0), (0.5, 1.0, 0.5))]
    cfg = EKGConfig(neighbour_radius_m=1.0, receptacle_weight=1.0)
    cats, psi, counts = relation_weights([room], cfg)
    i = {c: k for k, c in enumerate(cats)}
    assert psi[i["Book"], i["Shelf"]] == pytest.approx(1.0 + 1.0)       # touching + receptacle
    assert psi[i["Book"], i["Pen"]] == pytest.approx(1.0 - 0.5)         # gap 0.6 - 0.1 = 0.5
    assert psi[i["Pen"], i["Shelf"]] == pytest.approx(1.0 - 0.1)        # gap x: 0.6-0.5 = 0.1
    assert psi[i["Chair"]].sum() == 0.0                                 # gap 2.75 > r
    assert np.allclose(psi, psi.T)


def test_eq4_normalisation_hand_computed():
    psi = np.array([[0.0, 2.0], [2.0, 1.0]])
    m = normalise_columns_to_rows(psi, smoothing=1.0)
    # P(c0 | c1) = (psi[0,1] + 1) / (psi[0,1] + psi[1,1] + 2) = 3 / 5
    assert m[1, 0] == pytest.approx(3 / 5)
    assert m[0, 1] == pytest.approx(3 / 4)
    assert np.allclose(m.sum(1), 1.0)


def test_shipped_ekg_is_valid_and_built_from_120_rooms(shipped_ekg):
    e = shipped_ekg
    assert e.source["rooms"] == 120 and e.source["sha256"]
    assert "Floor" not in e.categories and len(e) == 117
    assert np.all(np.isfinite(e.matrix)) and e.matrix.max() <= 1 and e.matrix.min() > 0
    assert np.allclose(e.matrix.sum(1), 1.0)


def test_rebuild_matches_shipped_file(shipped_ekg, cfg):
    rebuilt = build_ekg(cfg=cfg.ekg)
    assert rebuilt.categories == shipped_ekg.categories
    assert np.allclose(rebuilt.matrix, shipped_ekg.matrix)
    assert rebuilt.room_types.to_dict(rebuilt.categories) == \
        shipped_ekg.room_types.to_dict(shipped_ekg.categories)


def test_paper_example_holds_on_real_pairs(shipped_ekg):
    # "books are typically found in a bookcase ... P(book|bookcase) > P(bookcase|book)":
    # iTHOR's bookcase is the ShelvingUnit; and pillows sit on sofas but also on beds/armchairs.
    e = shipped_ekg
    assert e.prob("Book", "ShelvingUnit") > e.prob("ShelvingUnit", "Book")
    assert e.prob("Pillow", "Sofa") > e.prob("Sofa", "Pillow")
    assert e.top("Toilet", 1)[0][0] == "ToiletPaper"


def test_coco_mapping_targets_exist_in_ekg(shipped_ekg):
    assert set(COCO_TO_THOR.values()) <= set(shipped_ekg.categories)


def test_unknown_and_unseen_categories(shipped_ekg):
    assert shipped_ekg.prob("Spaceship", "Bed") == 0.0
    assert shipped_ekg.prob("Bed", "Spaceship") == pytest.approx(1 / len(shipped_ekg))
    # a category without any relation gets a uniform row, not NaN
    m = normalise_columns_to_rows(np.zeros((3, 3)), 0.01)
    assert np.allclose(m, 1 / 3)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.floats(0, 50), min_size=4, max_size=4), min_size=4, max_size=4),
       st.floats(1e-4, 5))
def test_rows_are_distributions(rows, alpha):
    psi = np.array(rows)
    psi = psi + psi.T
    m = normalise_columns_to_rows(psi, alpha)
    assert np.all(m > 0) and np.all(m <= 1)
    assert np.allclose(m.sum(1), 1.0)
    ExternalKnowledgeGraph(list("abcd"), m)  # validates


def test_save_load_identity(tmp_path, ekg):
    ekg.updates["instance_counts"]["Bed"] = 3
    p = ekg.save(tmp_path / "e.json")
    back = ExternalKnowledgeGraph.load(p)
    assert back.to_dict() == ekg.to_dict()
    assert not list(tmp_path.glob(".*tmp"))


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.update(version=0), "version"),
    (lambda d: d.update(format="other"), "format"),
    (lambda d: d["matrix"][0].__setitem__(0, 1.5), "matrix"),
    (lambda d: d["matrix"].pop(), "matrix"),
    (lambda d: d["categories"].__setitem__(1, d["categories"][0]), "categories"),
    (lambda d: d.pop("categories"), "categories"),
    (lambda d: d.update(room_types=[1, 2]), "room_types"),
    (lambda d: d["room_types"]["counts"].pop(), "room_types.counts"),
    (lambda d: d["room_types"]["counts"][3].__setitem__(0, "many"), "room_types.counts"),
    (lambda d: d["room_types"]["counts"][3].__setitem__(0, -1), "non-negative"),
    (lambda d: d["room_types"].update(types=["Kitchen", "Kitchen", "Bedroom", "Bathroom"]),
     "distinct"),
])
def test_bad_files_are_refused(tmp_path, shipped_ekg, mutate, field):
    d = shipped_ekg.to_dict()
    mutate(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(EKGFormatError, match=field):
        ExternalKnowledgeGraph.load(p)


def test_damaged_file(tmp_path, shipped_ekg):
    p = tmp_path / "cut.json"
    p.write_text(json.dumps(shipped_ekg.to_dict())[:5000])
    with pytest.raises(EKGFormatError, match="damaged"):
        ExternalKnowledgeGraph.load(p)


def test_builder_cli(tmp_path, capsys):
    out = tmp_path / "ekg.json"
    assert main(["--output", str(out), "--show", "Bed"]) == 0
    assert "P(. | Bed)" in capsys.readouterr().out
    assert ExternalKnowledgeGraph.load(out).source["rooms"] == 120
    assert main(["--metadata", str(tmp_path / "missing.json"), "--output", str(out)]) == 2


def test_set_row_replaces_one_target_row(shipped_ekg):
    ekg = ExternalKnowledgeGraph.from_dict(shipped_ekg.to_dict())
    before = ekg.matrix.copy()
    assert ekg.set_row("Toilet", {"Bed": 3.0, "Sofa": 1.0, "Spaceship": 5.0}) == 2
    assert ekg.prob("Bed", "Toilet") == pytest.approx(0.75)
    assert ekg.prob("Sofa", "Toilet") == pytest.approx(0.25)
    assert ekg.prob("Toilet", "Toilet") == 0.0          # not named: 0
    j = ekg.index["Toilet"]
    others = np.delete(np.arange(len(ekg)), j)
    assert np.array_equal(ekg.matrix[others], before[others])  # other rows untouched
    for row, text in (({"Bed": -0.1}, "not a probability"), ({"Bed": float("nan")},
                      "not a probability"), ({"Spaceship": 1.0}, "no known category")):
        with pytest.raises(ValueError, match=text):
            ekg.set_row("Toilet", row)
    with pytest.raises(ValueError, match="unknown target category 'Spaceship'"):
        ekg.set_row("Spaceship", {"Bed": 1.0})
    assert ekg.prob("Bed", "Toilet") == pytest.approx(0.75)  # a refused row changes nothing

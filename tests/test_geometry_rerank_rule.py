"""The cross-section re-ranking's learned rule: its features (by construction), the
perceptron and its file, the order it gives in the stage, and the trainer's command."""

from __future__ import annotations

import numpy as np
import pytest
from ledgepose.geometry.cross_section import (
    CHANNELS,
    PROFILE_BINS,
    CrossSectionModel,
    joint_best,
    rerank_order,
)
from ledgepose.geometry.rerank_rule import RULE_FEATURES, RerankRule, rule_features
from ledgepose.models.cross_section_net import CrossSectionNet

_IDX = {n: i for i, n in enumerate(RULE_FEATURES)}


def _terms(k: int) -> dict[str, np.ndarray]:
    return {"ranker_logit": np.linspace(3.0, -1.0, k), "hand": np.full(k, 0.5),
            "fit": np.r_[0.9, np.full(k - 1, np.nan)], "width_px": np.full(k, 10.0),
            "orientation_deg": np.r_[0.0, 179.0, 3.0, 20.0][:k], "contrast": np.ones(k)}


def test_features_by_construction() -> None:
    scores = np.array([-2.0, -np.inf, -5.0, -1.0])
    edge_lp = np.array([[-1.0, -1.0], [-np.inf, -3.0], [-2.0, -3.0], [-0.5, -0.5]])
    f = rule_features(scores, edge_lp, -0.5, np.array([-0.2, -0.3]), _terms(4), (5.0, 20.0))
    assert f.shape == (4, len(RULE_FEATURES)) and np.isfinite(f).all()
    col = {n: f[:, i] for n, i in _IDX.items()}
    np.testing.assert_allclose(col["profile_score"], [-0.2, -6.0, -0.5, -0.1])
    np.testing.assert_allclose(col["inside_profile"], [1, 0, 1, 1])
    np.testing.assert_allclose(col["place"], np.arange(4) / 4)
    np.testing.assert_allclose(col["ranker_logit_gap"], (np.linspace(3, -1, 4) - 3) / 5)
    np.testing.assert_allclose(col["has_fit"], [1, 0, 0, 0])
    np.testing.assert_allclose(col["log_fit"][0], np.log(0.9) / 5)
    np.testing.assert_allclose(col["angle_to_first"], [0.0, 1.0, 3.0, 5.0])  # mod 180, cut at 5
    np.testing.assert_allclose(col["profile_place"], np.array([1, 3, 2, 0]) / 4)
    np.testing.assert_allclose(col["profile_best"], [0, 0, 0, 1])
    np.testing.assert_allclose(col["profile_gap"], np.array([-1.5, -59.5, -4.5, -0.5]) / 10)
    np.testing.assert_allclose(col["log_width_rel"], np.log(10 / np.sqrt(5 * 20)))
    # missing factors are neutral: prior 1 (log 0), the others 0
    assert (col["log_prior"] == 0).all() and (col["homogeneity"] == 0).all()
    assert rule_features(np.zeros(0), np.zeros((0, 2)), 0.0, np.zeros(2), {},
                         (1, 2)).shape == (0, len(RULE_FEATURES))


def test_joint_best() -> None:
    lp = np.full((2, PROFILE_BINS), -50.0)
    lp[0, 100], lp[1, 112], lp[1, 140] = -0.1, -0.2, -0.05
    offs, s = joint_best(lp, (5.0, 20.0))  # 140 - 100 is outside the range
    np.testing.assert_allclose(offs, [100 - PROFILE_BINS / 2, 112 - PROFILE_BINS / 2])
    assert s == pytest.approx(-0.3)
    assert joint_best(lp, (300.0, 400.0))[1] == -np.inf


def _rule(weight_on: str) -> RerankRule:
    w = np.zeros((len(RULE_FEATURES), 1))
    w[_IDX[weight_on], 0] = 1.0
    return RerankRule([(w, np.zeros(1))])


def test_rule_file_and_checks(tmp_path) -> None:
    rng = np.random.default_rng(0)
    layers = [(rng.normal(size=(len(RULE_FEATURES), 4)), rng.normal(size=4)),
              (rng.normal(size=(4, 1)), rng.normal(size=1))]
    rule = RerankRule(layers, meta={"command": "x"})
    x = rng.normal(size=(3, 5, len(RULE_FEATURES)))
    ref = np.maximum(x @ layers[0][0] + layers[0][1], 0) @ layers[1][0] + layers[1][1]
    np.testing.assert_allclose(rule.scores(x), ref[..., 0])
    model = CrossSectionModel(CrossSectionNet(len(CHANNELS), 8, (1, 2)), 1.5, 6, rule=rule)
    model.save(tmp_path / "m.pt")
    back = CrossSectionModel.load(tmp_path / "m.pt")
    np.testing.assert_allclose(back.rule.scores(x), rule.scores(x))
    assert back.rule.meta == {"command": "x"}
    assert CrossSectionModel(model.net).rule is None
    with pytest.raises(ValueError, match="fitted on features"):
        RerankRule(layers, features=("a", "b"))
    with pytest.raises(ValueError, match="does not take"):
        RerankRule([(np.zeros((3, 1)), np.zeros(1))])
    with pytest.raises(ValueError, match="outputs, not 1"):
        RerankRule([(np.zeros((len(RULE_FEATURES), 2)), np.zeros(2))])
    with pytest.raises(ValueError, match="cannot be read"):
        RerankRule.from_dict({"layers": 3})


def test_rule_orders_the_candidates() -> None:
    img = np.full((100, 120), 0.2, np.float32)
    img[40:52] = 0.9
    cands = [np.array([[5.0, a, 115.0, a], [5.0, b, 115.0, b]])
             for a, b in ((30, 40), (40, 52), (52, 70))]
    net = CrossSectionNet(len(CHANNELS), 8, (1, 2))
    model = CrossSectionModel(net, runtime="torch", rule=_rule("ranker_logit"))
    terms = {"ranker_logit": np.array([0.0, 1.0, 5.0]), "hand": np.ones(3),
             "width_px": np.array([10.0, 12.0, 18.0]), "orientation_deg": np.zeros(3)}
    order, info = rerank_order(img, cands, (0, 0, 119, 100), None, model, terms, (5.0, 30.0))
    assert order == [2, 1, 0] and info["features"].shape == (3, len(RULE_FEATURES))
    np.testing.assert_allclose(info["rule_scores"], [0.0, 0.2, 1.0])
    # without the factors the rule cannot run: the profile rule orders them
    order2, info2 = rerank_order(img, cands, (0, 0, 119, 100), None, model)
    assert "features" not in info2 and "rule_scores" not in info2 and sorted(order2) == [0, 1, 2]
    # a search without the learned ranker (no logits): the profile rule, as fitted
    no_logit = {k: v for k, v in terms.items() if k != "ranker_logit"}
    _, info4 = rerank_order(img, cands, (0, 0, 119, 100), None, model, no_logit, (5.0, 30.0))
    assert "rule_scores" not in info4 and info4["features"].shape == (3, len(RULE_FEATURES))
    # kept in the search's order, the features are still there (for collecting)
    model.keep_order = True
    order3, info3 = rerank_order(img, cands, (0, 0, 119, 100), None, model, terms, (5.0, 30.0))
    assert order3 == [0, 1, 2] and info3["features"].shape == (3, len(RULE_FEATURES))


def test_trainer_cli(tmp_path, capsys) -> None:
    from ledgepose.train.rerank_rule import cli

    out = tmp_path / "r.pt"
    assert cli(["--n", "12", "--seed", "1310000", "--detector-n", "4", "--detector-seed",
                "1310200", "--val-n", "7", "--val-seed", "1310100", "--val-detector-n", "3",
                "--val-detector-seed", "1310300", "--epochs", "2", "--hidden", "4",
                "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| true | 7 |" in text and "learned rule" in text
    m = CrossSectionModel.load(out)
    assert m.rule is not None and [w.shape for w, _ in m.rule.layers] == [
        (len(RULE_FEATURES), 4), (4, 1)]
    v = m.rule.meta["validation"]
    assert set(v) == {"true", "detector"} and v["true"]["boxes"] == 7
    for r in v.values():
        assert 0 <= r["search"] <= r["any"] <= r["boxes"]
        assert 0 <= r["learned_rule"] <= r["any"] and 0 <= r["profile_rule"] <= r["any"]
    assert "--n 12" in m.rule.meta["command"]
    assert cli(["--n", "3", "--detector-n", "0"]) == 2 and cli(["--workers", "0"]) == 2
    assert cli(["--hidden", "-1"]) == 2 and cli(["--out", str(tmp_path / "x.json")]) == 2


def test_stage_switch() -> None:
    """The shipped model's rule orders the stage's candidates; ``cross_section_rule=False``
    gives the profile rule's order."""
    from ledgepose.geometry import GeometryConfig, estimate
    from ledgepose.geometry.cross_section import default_cross_section_model, rank_order

    from ledgepose.synth.thermal import render_scene, scene_seed

    model = default_cross_section_model()
    assert model is not None and model.rule is not None  # shipped with a rule
    sc = render_scene(scene_seed(7, 3), negative=False)
    kw = {"camera": sc.camera, "altitude_m": sc.altitude_m, "return_debug": True}
    _, on = estimate(sc.frame, sc.ledge.box, **kw)
    info = on["cross_section"]
    assert info["order"] == [int(i) for i in np.argsort(-info["rule_scores"], kind="stable")]
    _, off = estimate(sc.frame, sc.ledge.box, config=GeometryConfig(cross_section_rule=False),
                      **kw)
    info_off = off["cross_section"]
    assert "rule_scores" not in info_off
    assert info_off["order"] == rank_order(info_off["scores"], model.rank_weight)

from __future__ import annotations

import pytest

from control.fuzzy import (
    Atom,
    FuzzyCovariance,
    Rule,
    RuleBase,
    trapezoid,
)


def test_trapezoid_and_triangle() -> None:
    mf = (0.0, 1.0, 2.0, 4.0)
    assert [trapezoid(x, mf) for x in (-1, 0, 0.5, 1, 1.5, 2, 3, 4, 5)] == [
        0,
        0,
        0.5,
        1,
        1,
        1,
        0.5,
        0,
        0,
    ]
    assert trapezoid(0.8, (0.35, 0.8, 0.8, 1.3)) == 1.0  # triangle peak
    assert trapezoid(100.0, (1.9, 2.6, float("inf"), float("inf"))) == 1.0  # right shoulder
    assert trapezoid(0.0, (0.0, 0.0, 0.35, 0.6)) == 1.0  # left shoulder


def _x(**kw: float) -> dict[str, float]:
    base = dict(
        d_path=3.0,
        d_fl=3.0,
        d_fr=3.0,
        d_l=0.56,
        d_r=0.56,
        width=1.4,
        rho=7.0,
        d_goal=0.6,
        alpha=0.8,
    )
    base.update(kw)
    return base


def test_corridor_rule_fires_cn_low_gs_high() -> None:
    fz = FuzzyCovariance()
    r = fz.evaluate(_x())
    assert r.firing["R3"] == 1.0 and r.firing["R1"] == 0.0
    assert r.log_cov["CN"] < -1.5 and r.log_cov["GS"] > 1.5  # Sec. V: CN << GS in the corridor
    assert r.covariance["CN"] == pytest.approx(10 ** r.log_cov["CN"])


def test_obstacle_rule_makes_oa_dominant() -> None:
    r = FuzzyCovariance().evaluate(_x(d_path=0.3))
    assert r.firing["R1"] == 1.0
    assert r.log_cov["OA"] < -1.5 and r.log_cov["CN"] > 1.0


def test_or_and_not_semantics() -> None:
    fz = FuzzyCovariance()
    x = _x(d_path=0.8, d_fl=0.275)
    assert fz.memberships(x)["d_fl"]["NEAR"] == pytest.approx(0.5)
    firing = fz.evaluate(x).firing
    assert firing["R2"] == pytest.approx(0.5)  # min(MEDIUM=1, NOT NEAR = 0.5, 1)
    assert firing["R1"] == pytest.approx(0.5)  # max over the OR clause


def test_goal_side_opening_gives_gs_low() -> None:
    r = FuzzyCovariance().evaluate(_x(d_l=3.0, width=3.8, d_goal=3.0))
    assert r.firing["R9"] == 1.0 and r.log_cov["GS"] < -1.5


def test_weighted_average_defuzzification_and_default() -> None:
    rb = RuleBase(
        inputs={"a": {"LO": (0.0, 0.0, 0.0, 1.0), "HI": (0.0, 1.0, 1.0, 1.0)}},
        outputs={"LOW": -2.0, "MED": 0.0, "HIGH": 2.0},
        controllers=("X", "Y"),
        rules=(
            Rule("lo", ((Atom("a", "LO"),),), (("X", "LOW"),)),
            Rule("hi", ((Atom("a", "HI"),),), (("X", "HIGH"),)),
        ),
        default_weight=0.0,
    )
    fz = FuzzyCovariance(rb)
    r = fz.evaluate({"a": 0.25})  # LO 0.75, HI 0.25
    assert r.log_cov["X"] == pytest.approx((0.75 * -2 + 0.25 * 2) / 1.0)
    assert r.log_cov["Y"] == 0.0  # no rule mentions Y -> MED


def test_rule_base_validation() -> None:
    bad = RuleBase(
        inputs={"a": {"LO": (0.0, 0.0, 0.0, 1.0)}},
        outputs={"LOW": -2.0, "MED": 0.0},
        controllers=("X",),
        rules=(Rule("r", ((Atom("a", "NOPE"),),), (("X", "LOW"),)),),
    )
    with pytest.raises(ValueError):
        FuzzyCovariance(bad)

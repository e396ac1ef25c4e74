"""Fuzzy covariance assignment (paper Sec. II-B, refs [7], [8]; docs/control-design.md §1.1).

The rule base is DATA: membership functions per input variable and rules as tables
(antecedent in conjunctive normal form, consequents as singleton log10-covariance terms),
evaluated generically by a zero-order Sugeno engine.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

INF = math.inf

# A trapezoid (a, b, c, d); a triangle is (a, b, b, c). Shoulders use a == b or c == d.
MF = tuple[float, float, float, float]


def trapezoid(x: float, mf: MF) -> float:
    a, b, c, d = mf
    if x < a or x > d:
        return 0.0
    if x < b:
        return (x - a) / (b - a)
    if x <= c:
        return 1.0
    return (d - x) / (d - c) if d > c else 1.0


@dataclass(frozen=True, slots=True)
class Atom:
    """`var IS term` (or `var IS NOT term` when negated)."""

    var: str
    term: str
    negated: bool = False


@dataclass(frozen=True, slots=True)
class Rule:
    """IF AND_k (OR_j atom_kj) THEN controller -> output term (singleton)."""

    name: str
    when: tuple[tuple[Atom, ...], ...]
    then: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class RuleBase:
    inputs: Mapping[str, Mapping[str, MF]]  # variable -> term -> MF
    outputs: Mapping[str, float]  # output term -> log10 covariance
    rules: tuple[Rule, ...]
    controllers: tuple[str, ...]
    default: str = "MED"  # output when no rule on that controller fires
    default_weight: float = 0.05  # background rule, keeps the output continuous


def _d(near: MF, medium: MF, far: MF) -> dict[str, MF]:
    return {"NEAR": near, "MEDIUM": medium, "FAR": far}


_DIST = _d((0.0, 0.0, 0.35, 0.6), (0.35, 0.8, 0.8, 1.3), (0.9, 1.5, INF, INF))
# diagonal discs: NEAR only when the body edge is about 0.1 m away (PROPOSAL change, README)
_DIAG = _d((0.0, 0.0, 0.2, 0.35), (0.2, 0.5, 0.5, 1.0), (0.6, 1.2, INF, INF))


def A(var: str, term: str) -> Atom:
    return Atom(var, term)


def NOT(var: str, term: str) -> Atom:
    return Atom(var, term, True)


# docs/control-design.md §1.1 rule table (R1..R8); d_f is the path clearance d_path, R2: OA LOW.
PAPER_RULES = RuleBase(
    inputs={
        "d_path": _DIST,
        "d_fl": _DIAG,
        "d_fr": _DIAG,
        "d_goal": _DIST,
        "d_l": _DIST,
        "d_r": _DIST,
        "width": {
            "NARROW": (0.0, 0.0, 0.5, 0.7),
            "CORRIDOR": (0.6, 0.9, 1.8, 2.3),
            "WIDE": (1.9, 2.6, INF, INF),
        },
        "rho": {"CLOSE": (0.0, 0.0, 0.5, 1.0), "DISTANT": (0.5, 1.0, INF, INF)},
        # goal bearing alpha (Fig. 2), rad, + = left: an opening on the goal side (PROPOSAL)
        "alpha": {
            "RIGHT": (-INF, -INF, -0.8, -0.3),
            "AHEAD": (-0.5, 0.0, 0.0, 0.5),
            "LEFT": (0.3, 0.8, INF, INF),
        },
    },
    outputs={"LOW": -2.0, "MED": 0.0, "HIGH": 2.0},
    controllers=("CN", "WF_L", "WF_R", "GS", "OA"),
    rules=(
        Rule(
            "R1",
            ((A("d_path", "NEAR"), A("d_fl", "NEAR"), A("d_fr", "NEAR")),),
            (("OA", "LOW"), ("CN", "HIGH"), ("WF_L", "HIGH"), ("WF_R", "HIGH"), ("GS", "HIGH")),
        ),
        Rule(
            "R2",
            (
                (A("d_path", "MEDIUM"),),
                (NOT("d_fl", "NEAR"),),
                (NOT("d_fr", "NEAR"),),
                (NOT("d_goal", "FAR"),),  # an opening toward the goal: GS leads (R9)
            ),
            (("OA", "LOW"), ("CN", "MED"), ("GS", "HIGH")),
        ),
        Rule(
            "R3",
            ((A("d_path", "FAR"),), (A("width", "CORRIDOR"),), (NOT("d_goal", "FAR"),)),
            (("CN", "LOW"), ("WF_L", "MED"), ("WF_R", "MED"), ("GS", "HIGH"), ("OA", "HIGH")),
        ),
        Rule(
            "R4",
            (
                (A("d_path", "FAR"),),
                (A("d_l", "NEAR"), A("d_l", "MEDIUM")),
                (A("d_r", "FAR"),),
                (NOT("alpha", "RIGHT"),),
            ),
            (("WF_L", "LOW"), ("GS", "MED"), ("OA", "HIGH")),
        ),
        Rule(
            "R5",
            (
                (A("d_path", "FAR"),),
                (A("d_r", "NEAR"), A("d_r", "MEDIUM")),
                (A("d_l", "FAR"),),
                (NOT("alpha", "LEFT"),),
            ),
            (("WF_R", "LOW"), ("GS", "MED"), ("OA", "HIGH")),
        ),
        # free space toward the goal (an opening on the goal side): the goal seeker takes
        # the robot through it (Sec. V narrative; PROPOSAL)
        Rule(
            "R9",
            ((A("d_goal", "FAR"),),),
            (("GS", "LOW"), ("CN", "HIGH"), ("WF_L", "HIGH"), ("WF_R", "HIGH")),
        ),
        Rule(
            "R6",
            ((A("d_path", "FAR"),), (A("d_l", "FAR"),), (A("d_r", "FAR"),)),
            (("GS", "LOW"), ("OA", "HIGH")),
        ),
        Rule(
            "R7",
            ((A("d_path", "FAR"),), (A("width", "WIDE"),)),
            (("GS", "LOW"), ("CN", "HIGH")),
        ),
        Rule("R8", ((A("rho", "CLOSE"),), (NOT("d_path", "NEAR"),)), (("GS", "LOW"),)),
    ),
)


@dataclass
class FuzzyResult:
    memberships: dict[str, dict[str, float]]
    firing: dict[str, float]
    log_cov: dict[str, float]
    covariance: dict[str, float] = field(default_factory=dict)


class FuzzyCovariance:
    """Generic zero-order Sugeno evaluation of a :class:`RuleBase` (min AND, max OR, 1-mu NOT)."""

    def __init__(self, rb: RuleBase = PAPER_RULES) -> None:
        self.rb = rb
        for r in rb.rules:  # validate the tables once
            for clause in r.when:
                for a in clause:
                    if a.var not in rb.inputs or a.term not in rb.inputs[a.var]:
                        raise ValueError(f"{r.name}: unknown {a.var} {a.term}")
            for c, t in r.then:
                if c not in rb.controllers or t not in rb.outputs:
                    raise ValueError(f"{r.name}: unknown output {c} {t}")
        self._cons = {
            c: [(i, rb.outputs[t]) for i, r in enumerate(rb.rules) for cc, t in r.then if cc == c]
            for c in rb.controllers
        }
        # compiled tables for the per-step path: only the (var, term) memberships the rules
        # read, as a flat list (grouped by variable); clauses as (index into it, negated)
        used = {(a.var, a.term) for r in rb.rules for clause in r.when for a in clause}
        atoms = [(v, t) for v, terms in rb.inputs.items() for t in terms if (v, t) in used]
        pos = {vt: i for i, vt in enumerate(atoms)}
        self._mfs = tuple(
            (v, tuple(mf for t, mf in rb.inputs[v].items() if (v, t) in used))
            for v in dict.fromkeys(v for v, _ in atoms)
        )
        self._when = tuple(
            tuple(tuple((pos[a.var, a.term], a.negated) for a in clause) for clause in r.when)
            for r in rb.rules
        )
        self._num0 = rb.default_weight * rb.outputs[rb.default]

    def memberships(self, x: Mapping[str, float]) -> dict[str, dict[str, float]]:
        return {
            v: {t: trapezoid(x[v], mf) for t, mf in terms.items()}
            for v, terms in self.rb.inputs.items()
        }

    def _strengths(self, x: Mapping[str, float]) -> list[float]:
        """Rule firing strengths: AND = min over clauses, OR = max within one, NOT = 1 - mu."""
        mu: list[float] = []
        add = mu.append
        for v, mfs in self._mfs:
            xv = x[v]
            for mf in mfs:
                add(trapezoid(xv, mf))
        out = []
        for clauses in self._when:
            w = 1.0
            for clause in clauses:
                o = 0.0
                for i, neg in clause:
                    m = 1.0 - mu[i] if neg else mu[i]
                    if m > o:
                        o = m
                if o < w:
                    w = o
            out.append(w)
        return out

    def _log_cov(self, strengths: list[float]) -> dict[str, float]:
        """Weighted average of the consequents per controller (log domain)."""
        rb = self.rb
        d0 = rb.outputs[rb.default]
        num0, den0 = self._num0, rb.default_weight
        log_cov: dict[str, float] = {}
        for c, cons in self._cons.items():
            num, den = num0, den0
            for i, o in cons:
                s = strengths[i]
                num += s * o
                den += s
            log_cov[c] = num / den if den > 0.0 else d0
        return log_cov

    def covariance(self, x: Mapping[str, float]) -> dict[str, float]:
        """Controller -> covariance only (``evaluate(x).covariance``, without the rest)."""
        out: dict[str, float] = {}
        for c, v in self._log_cov(self._strengths(x)).items():  # (a loop: no comprehension frame)
            out[c] = 10.0**v
        return out

    def evaluate(self, x: Mapping[str, float]) -> FuzzyResult:
        rb = self.rb
        strengths = self._strengths(x)
        log_cov = self._log_cov(strengths)
        return FuzzyResult(
            memberships=self.memberships(x),
            firing={r.name: s for r, s in zip(rb.rules, strengths, strict=True)},
            log_cov=log_cov,
            covariance={c: 10.0**v for c, v in log_cov.items()},
        )

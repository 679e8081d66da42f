"""Conformity decisions: a dimension against its tolerance with its expanded
uncertainty (ISO 14253-1), and a part's verdict from its dimensions.

Tolerances are signed deviations from the nominal: the limits are
``LSL = nominal + tol_lower`` and ``USL = nominal + tol_upper``. With the expanded
uncertainty ``U = k·u`` (k = 2, about 95 % coverage for a normal distribution):

* ``guard_banded`` (ISO 14253-1 sec. 5, the default): conformance is proven when
  ``LSL + U <= value <= USL - U`` (``pass``), nonconformance when ``value < LSL - U`` or
  ``value > USL + U`` (``fail``); in between (within U of a limit, either side) neither
  is proven: ``indeterminate``. A tolerance band narrower than 2U can never pass.
* ``simple`` (simple acceptance, ILAC-G8 sec. 4.2.1): ``pass`` inside the limits, ``fail``
  outside; the dimension still reports ``near_limit`` (within U of a limit), which the
  guard-banded rule would have called indeterminate.

A dimension whose feature the measurement could not form is ``missing``.

A part's verdict (:func:`decide_verdict`): ``indeterminate`` when the thickness is not
known (every length on the upper face depends on it), else ``fail`` when any dimension
fails (proven nonconforming, whatever is missing), else ``incomplete`` when a dimension
is missing or the measurement could not be aligned to the program, else
``indeterminate`` when any dimension is, else ``pass``. Each non-pass verdict lists its
reasons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["DecisionRule", "Verdict", "RULES", "STATES", "VERDICTS", "dimension_state", "decide_verdict"]

RULES = ("guard_banded", "simple")
STATES = ("pass", "fail", "indeterminate", "missing")
VERDICTS = ("pass", "fail", "indeterminate", "incomplete")

# Coverage factor of the expanded uncertainty (GUM 6.2; ISO 14253-1 uses U at k = 2).
COVERAGE_K = 2.0

# Values exactly on a limit pass (ends included); floating-point round-off of the
# nominal + deviation sums must not flip that.
LIMIT_EPS = 1e-12


@dataclass(frozen=True)
class DecisionRule:
    """How a dimension is judged: ``rule`` (one of :data:`RULES`) and the coverage
    factor ``k`` of ``U = k·u``."""

    rule: str = "guard_banded"
    k: float = COVERAGE_K

    def __post_init__(self):
        if self.rule not in RULES:
            raise ValueError(f"decision_rule.rule must be one of {RULES}, got {self.rule!r}")
        if not (self.k > 0 and self.k < 10):
            raise ValueError(f"decision_rule.k must be in (0, 10), got {self.k!r}")

    def to_dict(self) -> dict:
        return {"rule": self.rule, "k": float(self.k)}

    @classmethod
    def from_dict(cls, d) -> "DecisionRule":
        if d is None:
            return cls()
        if isinstance(d, str):
            return cls(d)
        if not isinstance(d, dict):
            raise ValueError("decision_rule must be {'rule': 'guard_banded' | 'simple', 'k': 2.0}")
        try:
            k = float(d.get("k", COVERAGE_K))
        except (TypeError, ValueError):
            raise ValueError(f"decision_rule.k must be a number, got {d.get('k')!r}") from None
        return cls(str(d.get("rule", "guard_banded")), k)


def dimension_state(value, nominal, tol_lower, tol_upper, U, rule: DecisionRule) -> tuple[str | None, bool | None]:
    """(state, near_limit) of one dimension; state None without a tolerance.

    A tolerance may be one-sided (``tol_lower`` None: no lower limit, as for a profile
    or a position, whose natural bound 0 is no limit). ``U``: the expanded uncertainty
    (None: unknown, then nothing is proven and the guard-banded rule says
    ``indeterminate``)."""
    if value is None:
        return ("missing" if nominal is not None else None), None
    if nominal is None or (tol_lower is None and tol_upper is None):
        return None, None
    lo = -math.inf if tol_lower is None else nominal + tol_lower
    hi = math.inf if tol_upper is None else nominal + tol_upper
    inside = lo - LIMIT_EPS <= value <= hi + LIMIT_EPS
    if U is None:
        return ("indeterminate" if rule.rule == "guard_banded" else ("pass" if inside else "fail")), None
    near = bool(min(abs(value - lo), abs(value - hi)) < U)
    if rule.rule == "simple":
        return ("pass" if inside else "fail"), near
    if lo + U - LIMIT_EPS <= value <= hi - U + LIMIT_EPS:
        return "pass", False
    if value < lo - U - LIMIT_EPS or value > hi + U + LIMIT_EPS:
        return "fail", near
    return "indeterminate", True


@dataclass(frozen=True)
class Verdict:
    """A part's verdict (one of :data:`VERDICTS`), why, and under which rule."""

    state: str
    reasons: tuple[str, ...] = ()
    rule: DecisionRule = field(default_factory=DecisionRule)

    def to_dict(self) -> dict:
        return {"verdict": self.state, "verdict_reasons": list(self.reasons), "decision_rule": self.rule.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "Verdict":
        return cls(str(d["verdict"]), tuple(d.get("verdict_reasons") or ()), DecisionRule.from_dict(d.get("decision_rule")))


def _fmt(d) -> str:
    """``name = value unit``, with the digits a 0.001-unit tolerance needs (``11.9990 mm``,
    ``89.980 deg``): a rounded ``12`` would hide how far out the part is."""
    if d.value is None:
        return d.name
    extra = getattr(d, "extra", None)
    unit = extra.get("unit", "mm") if isinstance(extra, dict) else "mm"
    digits = 3 if unit == "deg" else 4
    return f"{d.name} = {d.value:.{digits}f} {unit}"


def decide_verdict(dimensions, rule: DecisionRule, *, thickness_known: bool = True, aligned: bool = True,
                   missing_features=()) -> Verdict:
    """The verdict of a checked part (see the module docstring). ``dimensions``: objects
    with ``name``, ``value``, ``state``; ``missing_features``: names of program features
    not found in the image."""
    by_state: dict[str, list] = {s: [] for s in STATES}
    for d in dimensions:
        if d.state in by_state:
            by_state[d.state].append(d)
    reasons: list[str] = []
    if not aligned:
        reasons.append("the measurement could not be aligned to the part program")
    for name in missing_features:
        reasons.append(f"feature {name} not found")
    miss = by_state["missing"]
    if miss:
        reasons.append(f"{len(miss)} dimension(s) could not be measured: {', '.join(d.name for d in miss[:10])}"
                       + (" ..." if len(miss) > 10 else ""))
    fails, indet = by_state["fail"], by_state["indeterminate"]
    if fails:
        reasons.append(f"{len(fails)} dimension(s) out of tolerance: {', '.join(_fmt(d) for d in fails[:10])}"
                       + (" ..." if len(fails) > 10 else ""))
    if indet:
        reasons.append(f"{len(indet)} dimension(s) within the uncertainty U of a limit: "
                       + ", ".join(d.name for d in indet[:10]) + (" ..." if len(indet) > 10 else ""))
    if not thickness_known:
        return Verdict("indeterminate", ("thickness unknown",) + tuple(reasons), rule)
    if fails:
        state = "fail"
    elif miss or not aligned or missing_features:
        state = "incomplete"
    elif indet:
        state = "indeterminate"
    else:
        state = "pass"
    return Verdict(state, tuple(reasons), rule)

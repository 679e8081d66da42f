"""Gauge studies: is the measuring system fit for a tolerance?

Two studies, each a pure function of the measured values:

* :func:`type1_study` — a type-1 study (VDA 5 §5 / Bosch booklet 10): one reference
  part with a known value ``x_m`` measured ``n >= 25`` times by one operator.
  Potential and critical capability of the gauge::

      Cg  = (K/100 · T) / (L · s)                 K = 20 %, L = 6
      Cgk = (K/200 · T − |x̄ − x_m|) / (L/2 · s)

  with ``s`` the sample standard deviation (n − 1) and ``T`` the tolerance width
  (USL − LSL). The gauge is capable when Cg >= 1.33 and Cgk >= 1.33. The bias
  ``x̄ − x_m`` is also tested against zero with Student's t (AIAG MSA 4th ed., bias
  study).

* :func:`grr_anova` — a crossed gauge R&R by the ANOVA method of the AIAG MSA
  manual (4th ed., ch. III sec. B, "Analysis of Variance (ANOVA) Method" and
  Appendix A): ``k`` appraisers × ``n`` parts × ``r`` trials, balanced. Two-way ANOVA
  with interaction; when the appraiser-by-part interaction is not significant
  (p >= ``alpha_interaction``, AIAG's 0.05 by default; Minitab removes it at 0.25) it is
  pooled into the repeatability term, as the manual does in its worked example.
  Variance components (negative estimates set to 0)::

      EV²  = MS_e                                   repeatability
      INT² = (MS_ap − MS_e) / r                     interaction (not pooled)
      AV²  = (MS_a − MS_ap) / (n r)                 reproducibility
      PV²  = (MS_p − MS_ap) / (k r)                 part variation
      GRR² = EV² + AV² + INT²,  TV² = GRR² + PV²

  (pooled: MS_ap and MS_e replaced by the pooled error mean square). Results as
  standard deviations, ``%`` of total variation (100·x/TV), ``%`` of the tolerance
  (100·6x/T) and the number of distinct categories ndc = ⌊1.41·PV/GRR⌋.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["Type1Study", "GrrAnova", "type1_study", "grr_anova", "TYPE1_MIN_N", "CAPABLE_CG"]

TYPE1_MIN_N = 25  # VDA 5: at least 25 repeats (Bosch booklet 10 recommends 50)
TYPE1_K_PERCENT = 20.0  # share of the tolerance the gauge's spread may take (VDA 5, Bosch)
TYPE1_L = 6.0  # spread taken as ±3 s
CAPABLE_CG = 1.33  # acceptance limit for Cg and Cgk (VDA 5, Bosch booklet 10)
NDC_FACTOR = 1.41  # √2: AIAG's ndc = 1.41·PV/GRR
ALPHA_INTERACTION = 0.05  # AIAG: pool the interaction when it is not significant at 5 %
GRR_ACCEPT_PCT, GRR_MARGINAL_PCT = 10.0, 30.0  # AIAG acceptance of %GRR


@dataclass(frozen=True)
class Type1Study:
    n: int
    reference: float
    tolerance: float
    mean: float
    std: float
    bias: float
    t_bias: float | None
    p_bias: float | None  # two-sided p-value of bias = 0
    cg: float | None
    cgk: float | None
    capable: bool
    min_tolerance: float  # smallest tolerance for which this gauge would reach Cg = 1.33

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class GrrAnova:
    appraisers: int
    parts: int
    trials: int
    anova: tuple[dict, ...]  # rows: source, df, ss, ms, f, p
    interaction_pooled: bool
    ev: float  # standard deviations
    av: float
    interaction: float
    grr: float
    pv: float
    tv: float
    pct_tv: dict[str, float]  # % of total variation
    pct_contribution: dict[str, float]  # % of total variance
    pct_tolerance: dict[str, float] | None  # 100·6σ/T
    ndc: int
    acceptance: str  # "acceptable" | "marginal" | "unacceptable" (AIAG on %GRR of TV)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["anova"] = [dict(r) for r in self.anova]
        return d


def type1_study(values, reference: float, tolerance: float) -> Type1Study:
    """Type-1 study of ``values`` (one part, repeated) against its reference value."""
    v = np.asarray(values, dtype=float).ravel()
    if v.size < TYPE1_MIN_N:
        raise ValueError(f"a type-1 study needs at least {TYPE1_MIN_N} repeats, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError("type-1 values must be finite")
    if not (tolerance > 0 and math.isfinite(tolerance)):
        raise ValueError("the tolerance width must be a positive number")
    n = int(v.size)
    mean = float(v.mean())
    s = float(v.std(ddof=1))
    bias = mean - float(reference)
    k = TYPE1_K_PERCENT / 100.0
    if s > 0:
        cg = k * tolerance / (TYPE1_L * s)
        cgk = (k / 2 * tolerance - abs(bias)) / (TYPE1_L / 2 * s)
        t = bias / (s / math.sqrt(n))
        p = float(2 * stats.t.sf(abs(t), n - 1))
    else:
        cg = cgk = t = p = None
    capable = cg is not None and cg >= CAPABLE_CG and cgk >= CAPABLE_CG
    min_tol = CAPABLE_CG * TYPE1_L * s / k
    return Type1Study(n, float(reference), float(tolerance), mean, s, bias, t, p, cg, cgk, capable, min_tol)


@dataclass(frozen=True)
class _TwoWayAnova:
    """Sums of squares and degrees of freedom of the crossed design ``x[a, t, p]``
    (appraiser, part, their interaction, repeatability), and the derived mean squares."""

    k: int  # appraisers
    r: int  # trials
    n: int  # parts
    ss_a: float
    ss_p: float
    ss_ap: float
    ss_e: float
    ss_total: float

    @classmethod
    def of(cls, x: np.ndarray) -> _TwoWayAnova:
        k, r, n = x.shape
        g = x.mean()
        a_mean = x.mean(axis=(1, 2))
        p_mean = x.mean(axis=(0, 1))
        cell = x.mean(axis=1)  # (k, n)
        return cls(
            k, r, n,
            ss_a=n * r * float(((a_mean - g) ** 2).sum()),
            ss_p=k * r * float(((p_mean - g) ** 2).sum()),
            ss_ap=r * float(((cell - a_mean[:, None] - p_mean[None, :] + g) ** 2).sum()),
            ss_e=float(((x - cell[:, None, :]) ** 2).sum()),
            ss_total=float(((x - g) ** 2).sum()),
        )

    @property
    def dfs(self) -> tuple[int, int, int, int]:
        k, r, n = self.k, self.r, self.n
        return k - 1, n - 1, (k - 1) * (n - 1), k * n * (r - 1)

    @property
    def mean_squares(self) -> tuple[float, float, float, float]:
        df_a, df_p, df_ap, df_e = self.dfs
        return self.ss_a / df_a, self.ss_p / df_p, self.ss_ap / df_ap, self.ss_e / df_e


def grr_anova(x, tolerance: float | None = None, alpha_interaction: float = ALPHA_INTERACTION) -> GrrAnova:
    """Crossed gauge R&R, ANOVA method. ``x[a, t, p]``: appraiser a, trial t, part p."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 3:
        raise ValueError("gauge R&R data must be appraisers x trials x parts")
    k, r, n = x.shape
    if k < 2 or r < 2 or n < 2:
        raise ValueError(f"gauge R&R needs >= 2 appraisers, trials and parts, got {k}, {r}, {n}")
    if not np.all(np.isfinite(x)):
        raise ValueError("gauge R&R values must be finite")
    t = _TwoWayAnova.of(x)
    rows, pooled = _anova_table(t, alpha_interaction)
    sd, var = _variance_components(t, pooled)
    tv2 = var["grr"] + var["pv"]
    tv = math.sqrt(tv2)
    pct_tv = {key: (100.0 * val / tv if tv > 0 else 0.0) for key, val in sd.items()}
    pct_c = {key: (100.0 * val / tv2 if tv2 > 0 else 0.0) for key, val in var.items()}
    pct_tol = None
    if tolerance is not None:
        if not (tolerance > 0 and math.isfinite(tolerance)):
            raise ValueError("the tolerance width must be a positive number")
        pct_tol = {key: 100.0 * 6.0 * val / tolerance for key, val in sd.items()}
    ndc = int(math.floor(NDC_FACTOR * sd["pv"] / sd["grr"])) if sd["grr"] > 0 else 0
    g_pct = pct_tv["grr"]
    acceptance = "acceptable" if g_pct < GRR_ACCEPT_PCT else "marginal" if g_pct <= GRR_MARGINAL_PCT else "unacceptable"
    return GrrAnova(k, n, r, rows, pooled, sd["ev"], sd["av"], sd["interaction"], sd["grr"], sd["pv"], tv,
                    pct_tv, pct_c, pct_tol, ndc, acceptance)


def _anova_table(t: _TwoWayAnova, alpha_interaction: float) -> tuple[tuple[dict, ...], bool]:
    """The ANOVA table's rows and whether the interaction is pooled into the error
    (not significant at ``alpha_interaction``).

    Appraiser and part effects are tested against the interaction, as in the AIAG
    manual's ANOVA table (appraiser and part random, crossed); the pooling only changes
    the variance components."""
    df_a, df_p, df_ap, df_e = t.dfs
    ms_a, ms_p, ms_ap, ms_e = t.mean_squares
    f_ap = ms_ap / ms_e if ms_e > 0 else math.inf
    p_ap = float(stats.f.sf(f_ap, df_ap, df_e)) if ms_e > 0 else 0.0
    pooled = p_ap >= alpha_interaction

    def fp(ms, dfn):
        if ms_ap <= 0:
            return math.inf, 0.0
        f = ms / ms_ap
        return f, float(stats.f.sf(f, dfn, df_ap))

    f_a, p_a = fp(ms_a, df_a)
    f_p, p_p = fp(ms_p, df_p)
    rows = [
        {"source": "appraiser", "df": df_a, "ss": t.ss_a, "ms": ms_a, "f": f_a, "p": p_a},
        {"source": "part", "df": df_p, "ss": t.ss_p, "ms": ms_p, "f": f_p, "p": p_p},
        {"source": "appraiser_x_part", "df": df_ap, "ss": t.ss_ap, "ms": ms_ap, "f": f_ap, "p": p_ap},
        {"source": "repeatability", "df": df_e, "ss": t.ss_e, "ms": ms_e, "f": None, "p": None},
    ]
    if pooled:
        ms_err, df_err = (t.ss_ap + t.ss_e) / (df_ap + df_e), df_ap + df_e
        rows.append({"source": "pooled_error", "df": df_err, "ss": t.ss_ap + t.ss_e, "ms": ms_err, "f": None,
                     "p": None})
    rows.append({"source": "total", "df": t.k * t.n * t.r - 1, "ss": t.ss_total, "ms": None, "f": None, "p": None})
    return tuple(rows), pooled


def _variance_components(t: _TwoWayAnova, pooled: bool) -> tuple[dict[str, float], dict[str, float]]:
    """The variance components (module docstring; negative estimates set to 0) as
    standard deviations and as variances, keyed ev, av, interaction, grr, pv."""
    _, _, df_ap, df_e = t.dfs
    ms_a, ms_p, ms_ap, ms_e = t.mean_squares
    ms_err = (t.ss_ap + t.ss_e) / (df_ap + df_e) if pooled else ms_e
    ev2 = ms_err
    int2 = 0.0 if pooled else max(0.0, (ms_ap - ms_e) / t.r)
    denom = ms_err if pooled else ms_ap
    av2 = max(0.0, (ms_a - denom) / (t.n * t.r))
    pv2 = max(0.0, (ms_p - denom) / (t.k * t.r))
    grr2 = ev2 + av2 + int2
    var = {"ev": ev2, "av": av2, "interaction": int2, "grr": grr2, "pv": pv2}
    sd = {key: math.sqrt(v) for key, v in var.items()}
    return sd, var

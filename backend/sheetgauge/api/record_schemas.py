"""The measured record's parts as API schemas: features, contours, dimensions, verdict,
alignment and profile, each field the server sends (``docs/api.md``).

They mirror what the core's records write (``core.pipeline.MeasurementResult.to_dict``,
``core.dimensions.Dimension.to_dict``, ``core.parts.PartEvaluation.to_dict``); the test
``tests/api/test_record_schema.py`` checks a real measurement's JSON against
``/openapi.json`` with every object closed (no field the schema does not name), and the
dimension fields against ``Dimension.to_dict``, so a field added on one side only fails
there. The models themselves accept extra fields (``extra="allow"``): a response never
loses data because a schema lags behind.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from sheetgauge.core.decision import RULES, STATES, VERDICTS

VerdictState = Literal[VERDICTS]  # type: ignore[valid-type]
DimensionState = Literal[STATES]  # type: ignore[valid-type]
Rule = Literal[RULES]  # type: ignore[valid-type]
XY = list[float]


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow", populate_by_name=True)


class DecisionRuleOut(_Open):
    rule: Rule = Field(description="guard_banded (ISO 14253-1, the default) or simple acceptance")
    k: float = Field(description="coverage factor of U = k u")


class EdgeDefectOut(_Open):
    kind: Literal["burr", "nick", "speck"]
    angle_deg: float | None = None
    position_px: XY | None = None
    position_mm: XY | None = None
    depth_px: float | None = None
    depth_mm: float | None = None
    length_px: float | None = None
    length_mm: float | None = None
    n_points: int | None = None


class CircleOut(_Open):
    id: str
    contour_id: int
    center: XY = Field(description="centre in `units` (mm on the measurement plane, or px)")
    diameter: float = Field(description="diameter in `units`")
    center_px: XY = Field(description="centre in the image, px")
    roundness: float = Field(description="peak-to-valley of the radial residuals, in `units`")
    n_points: int
    center_se: XY | None = Field(None, description="standard errors of the centre, in `units`")
    diameter_se: float | None = Field(None, description="standard error of the diameter, in `units`")
    kind: Literal["hole", "outer"] | None = None
    roundness_filtered: float | None = Field(None, description="roundness without the edge defects, in `units`")
    n_outliers: int | None = Field(None, description="edge points left out of the fit (defects)")
    defects: list[EdgeDefectOut] | None = None


class ArcOut(_Open):
    id: str
    contour_id: int
    center: XY
    diameter: float
    center_px: XY
    roundness: float
    n_points: int
    start_angle: float = Field(description="degrees, image convention (x right, y down)")
    end_angle: float


class LineOut(_Open):
    id: str
    contour_id: int
    p1: XY = Field(description="end point in `units`")
    p2: XY
    straightness: float = Field(description="peak-to-valley of the residuals, in `units`")
    n_points: int
    length: float | None = None


class SlotOut(_Open):
    """A slot (two half circles joined by straight sides) or, in RectOut, a rounded
    rectangle; each size in px and mm (None in pixel mode) with its standard error."""

    id: str
    contour_id: int
    kind: Literal["hole", "outer"]
    center_px: XY
    center_px_se: XY | None = None
    center_mm: XY | None = None
    center_mm_se: XY | None = None
    length_px: float
    length_px_se: float | None = None
    length_mm: float | None = None
    length_mm_se: float | None = None
    width_px: float
    width_px_se: float | None = None
    width_mm: float | None = None
    width_mm_se: float | None = None
    axis_angle_deg: float = Field(description="degrees, image convention (x right, y down)")
    axis_angle_se_deg: float | None = None
    form_px: float | None = None
    form_mm: float | None = None
    rms_px: float | None = None
    n_points: int
    n_outliers: int | None = None
    defects: list[EdgeDefectOut] | None = None


class RectOut(SlotOut):
    corner_radius_px: float | None = None
    corner_radius_mm: float | None = None


class Features(_Open):
    circles: list[CircleOut]
    arcs: list[ArcOut]
    lines: list[LineOut]
    slots: list[SlotOut] | None = None
    rects: list[RectOut] | None = None


class ContourOut(_Open):
    id: int
    kind: Literal["outer", "hole"]
    upper: list[XY] = Field(description="upper-edge points in `units` (at most 2000)")
    upper_px: list[XY] = Field(description="upper-edge points in px")
    lower_px: list[XY] | None = Field(None, description="lower-edge points in px, where a lower edge was seen")
    touches_border: bool | None = None


class DimensionOut(_Open):
    """The contract's (docs/api.md) name, value, nominal, tol_lower, tol_upper and pass; the rest is sent
    by this version (records stored before it lack them)."""

    name: str
    value: float | None = Field(description="measured value in `units`; null when it could not be measured")
    nominal: float | None
    tol_lower: float | None = Field(description="signed deviation of the lower limit from the nominal")
    tol_upper: float | None = Field(description="signed deviation of the upper limit from the nominal")
    pass_: bool | None = Field(alias="pass", description="true/false when the rule decided it, null otherwise")
    kind: str | None = Field(None, description="diameter, center_distance, line_distance, position, slot_width, ...")
    u: float | None = Field(None, description="standard uncertainty (k = 1), in `units`")
    U: float | None = Field(None, description="expanded uncertainty k u (k of decision_rule), in `units`")
    deviation: float | None = Field(None, description="value - nominal")
    state: DimensionState | None = Field(None, description="pass | fail | indeterminate | missing; null without tolerance")
    near_limit: bool | None = Field(None, description="within U of a limit (shown under the simple rule too)")
    feature_ids: list[str] | None = Field(None, description="ids of the measured features (features.circles[].id, lines[].id)")
    status: Literal["ok", "missing"] | None = Field(None, description="deprecated: 'missing' is state 'missing'")
    uncertainty: float | None = Field(None, description="deprecated: the same as u")
    axis: XY | None = Field(None, description="extent dimensions: the unit axis measured along")
    angle_deg: float | None = Field(None, description="line distances: the angle between the two lines")
    missing: list[str] | None = Field(None, description="the program features that were not found")
    max_mm: float | None = Field(None, description="profile, line_profile: largest signed deviation (material outside / "
                                 "left of the line > 0)")
    min_mm: float | None = Field(None, description="profile, line_profile: smallest signed deviation")
    frame: Literal["datums", "best_fit"] | None = Field(None, description="position: the frame it was measured in")
    datums: list[str] | None = Field(None, description="position: the named lines B, C of the datum frame")
    dx: float | None = Field(None, description="position: centre deviation along datum B, in `units`")
    dy: float | None = Field(None, description="position: centre deviation across datum B, in `units`")
    u_dx: float | None = Field(None, description="position: standard uncertainty of `dx`, in `units`")
    u_dy: float | None = Field(None, description="position: standard uncertainty of `dy`, in `units`")
    unit: Literal["deg"] | None = Field(None, description="angle: the value's unit (degrees)")
    fit: Literal["mcc", "mic"] | None = Field(
        None, description="round-hole dimensions: the associated circle when not least squares (minimum "
        "circumscribed / maximum inscribed)")
    n_points: int | None = Field(None, description="line_profile: the edge points along the element")
    element: Literal["line", "arc"] | None = Field(None, description="line_profile: the kind of the named element")
    corner_gap_mm: float | None = Field(None, description="line_profile: points this close to the element's ends left out")
    scale_factor: float | None = Field(
        None, description="line_profile: the thermal factor the points were referred to 20 °C with (sent when not 1)")
    reason: str | None = Field(None, description="missing slot, arc or profile dimensions: why")


class Alignment(_Open):
    method: str = Field(description="holes, profile, holes+profile, or none")
    face: str | None = Field(None, description="up | down (| unknown without a calibrated plane)")
    mirrored: bool | None = None
    rotation_deg: float | None = None
    translation_mm: XY | None = None
    matched: dict[str, str] | None = Field(None, description="program hole name -> measured circle id")
    missing: list[str] | None = Field(None, description="program holes not found")
    lines: dict[str, str] | None = Field(None, description="program line name -> measured line id")


class Profile(_Open):
    u_mm: float | None = Field(None, description="standard uncertainty of one profile deviation")
    max_mm: float
    min_mm: float
    rms_mm: float
    max_abs_mm: float
    n_points: int
    corner_points_excluded: int
    corner_gap_mm: float
    scale_factor: float | None = Field(
        None, description="the thermal factor the measured points were referred to 20 °C with before the comparison "
        "(1: no temperature given)")


class ThicknessCheck(_Open):
    estimated_mm: float
    used_mm: float
    n_points: int
    consistent: bool
    wall_share: float | None = None


class PartResult(_Open):
    id: int | str
    area_px: float | None = None
    bbox_px: list[float] | None = None
    contours: list[ContourOut] | None = None
    features: Features | None = None
    dimensions: list[DimensionOut] | None = None
    verdict: VerdictState | None = None
    verdict_reasons: list[str] | None = None
    decision_rule: DecisionRuleOut | None = None
    alignment: Alignment | None = None
    profile: Profile | None = None


class Temperature(_Open):
    part_temperature_c: float
    temperature_u_c: float = Field(description="standard uncertainty of the part temperature, K")
    reference_c: float = Field(description="20 °C (ISO 1)")
    material: str
    alpha_per_k: float = Field(description="linear expansion coefficient, 1/K")
    factor: float = Field(description="every length and position was multiplied by this")
    rel_u: float = Field(description="relative standard uncertainty of the factor (in each length's u)")

"""Printable boards: SVG, PNG at a DPI, and the target JSON, consistent with each other."""

import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest

from sheetgauge.core.calibration import TargetSpec
from sheetgauge.core.targets.board import CircleGridLayout, CodedBoardLayout, coded_board, preferred_codes
from sheetgauge.core.targets.codes import bright_runs, is_valid_code
from sheetgauge.core.targets.coded import detect_coded_targets


def test_coded_board_png_decodes_to_its_json_at_the_right_places():
    b = coded_board(2, 3, 50.0, center_radius_mm=5.0, ring_inner_radius_mm=10.0, ring_outer_radius_mm=20.0)
    spec = TargetSpec.from_dict(b.target_json())  # the JSON is a valid api-v1 target
    assert spec.type == "coded_targets" and len(spec.codes) == 6
    dpi = 50.0
    png = b.png(dpi)
    img = cv2.GaussianBlur(png.astype(np.float32), (0, 0), 0.8)
    found = {t.code: t.ellipse_center_px for t in detect_coded_targets(img)}
    assert set(found) == set(spec.codes)
    px = 25.4 / dpi
    x0, y0 = b.extent_mm()[:2]
    for code, (x, y) in zip(spec.codes, spec.positions_mm):
        u, v = (x - x0 + 5.0) / px - 0.5, (y - y0 + 5.0) / px - 0.5  # 5 mm white page margin
        assert np.hypot(found[code][0] - u, found[code][1] - v) < 0.05  # fronto-parallel: no ellipse bias


def test_svg_is_well_formed_with_one_path_per_bright_run():
    b = coded_board(2, 2, 50.0)
    root = ET.fromstring(b.svg())
    ns = {"s": "http://www.w3.org/2000/svg"}
    assert root.get("width").endswith("mm")
    circles = root.findall(".//s:g/s:circle", ns)
    paths = root.findall(".//s:g/s:path", ns)
    assert len(circles) == 4
    assert len(paths) == sum(bright_runs(c) for c, _, _ in b.targets)


def test_board_rules():
    codes = preferred_codes(10)
    assert all(is_valid_code(c) for c in codes) and bright_runs(codes[0]) == 6
    with pytest.raises(ValueError):
        CodedBoardLayout(((7, 0.0, 0.0),))  # single run: not a valid code
    with pytest.raises(ValueError):
        CodedBoardLayout(((5, 0.0, 0.0), (9, 10.0, 0.0)))  # overlapping targets
    g = CircleGridLayout(3, 4, 20.0, 10.0)
    assert TargetSpec.from_dict(g.target_json()).n_points == 12
    assert g.png(50).shape == (int(np.ceil((2 * 20 + 40) / (25.4 / 50))), int(np.ceil((3 * 20 + 40) / (25.4 / 50))))
    svg = ET.fromstring(g.svg())
    assert len([e for e in svg.iter() if e.tag.endswith("circle")]) == 12  # one circle per dot

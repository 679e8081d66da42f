"""The four verdict states as the record view shows them (issue 12): the small simulated
part measured against its DXF program with the thickness given (pass), against a copy
whose hole nominal is 0.25 mm too small (fail), against the program without a thickness
(indeterminate, "thickness unknown") and against a drawing with one more hole than the
part has (incomplete, naming the hole). Each record is opened in the browser; the
verdict panel's state, headline and reasons are read off the page and a screenshot is
written to ``test-output/screenshots/verdict-<state>.png``."""

from __future__ import annotations

import json

import pytest

from .conftest import sign_in
from .test_parts_and_trend import small_part_dxf
from .test_workstation import active_calibration, api_measure, wait_result  # noqa: F401 (fixture)

pytestmark = pytest.mark.browser


def _extra_hole_dxf() -> bytes:
    """The small part's drawing with a second 6 mm hole the part does not have."""
    import io

    import ezdxf

    doc = ezdxf.read(io.StringIO(small_part_dxf().decode()))
    doc.modelspace().add_circle((15, -10), 3)
    s = io.StringIO()
    doc.write(s)
    return s.getvalue().encode()


def _post_part(c, name: str, **kw) -> dict:
    r = c.post("/parts", **kw)
    assert r.status_code == 201, r.text
    return r.json()


@pytest.fixture(scope="module")
def verdict_records(server, sim_images, active_calibration):  # noqa: F811 (fixture)
    """One finished record per verdict state, with the programs they were measured against."""
    with server.client() as c:
        dxf = {"dxf": ("small_part.dxf", small_part_dxf(), "application/dxf")}
        good = _post_part(c, "verdict-good", data={"name": "verdict-good", "thickness_mm": "0"}, files=dxf)
        prog = json.loads(json.dumps(good["program"]))
        hole = next(d for d in prog["dimensions"] if d["kind"] == "diameter")
        hole["nominal"] -= 0.25
        bad = _post_part(c, "verdict-fail", data={"name": "verdict-fail", "program": json.dumps(prog)})
        no_t = {k: v for k, v in good["program"].items() if k != "thickness_mm"}
        unknown = _post_part(c, "verdict-no-t", data={"name": "verdict-no-thickness", "program": json.dumps(no_t)})
        extra = _post_part(c, "verdict-extra", data={"name": "verdict-extra-hole", "thickness_mm": "0"},
                           files={"dxf": ("extra.dxf", _extra_hole_dxf(), "application/dxf")})
    recs = {}
    for state, part in (("pass", good), ("fail", bad), ("indeterminate", unknown), ("incomplete", extra)):
        rec = api_measure(server, sim_images["part"], calibration_id=active_calibration, part_id=part["id"],
                          serial_number=f"SN-VERDICT-{state}")
        assert rec["status"] == "done", rec.get("error")
        recs[state] = (rec, part)
    return recs


def _open(page, server, rec):
    page.goto(f"{server.url}/#/history/{rec['id']}")
    wait_result(page)
    return page.locator("[data-testid=verdict]")


@pytest.mark.parametrize("state", ["pass", "fail", "indeterminate", "incomplete"])
def test_each_verdict_state_is_drawn_with_its_reasons(page, server, verdict_records, shots, state):
    rec, part = verdict_records[state]
    assert rec["verdict"] == state, (rec["verdict"], rec["verdict_reasons"])
    sign_in(page, server)
    panel = _open(page, server, rec)
    assert panel.get_attribute("data-verdict") == state
    assert page.inner_text("[data-testid=verdict] .v-big") == state.upper()
    text = panel.inner_text()
    if state == "pass":
        assert rec["verdict_reasons"] == []
    if state == "fail":
        failed = [d["name"] for d in rec["dimensions"] if d["state"] == "fail"]
        hole = next(d["name"] for d in part["program"]["dimensions"] if d["kind"] == "diameter")
        assert failed == [hole]  # that dimension alone
        value = next(d["value"] for d in rec["dimensions"] if d["name"] == hole)
        assert f"{hole} = {value:.4f} mm" in text  # the reason says how far out, with its unit
        row = page.locator(f"[data-testid=dim-row][data-name='{hole}']")
        assert row.count() == 1
    if state == "indeterminate":
        assert rec["verdict_reasons"][0] == "thickness unknown"
        assert "thickness unknown" in text
    if state == "incomplete":
        missing = [d["name"] for d in rec["dimensions"] if d["state"] == "missing"]
        assert missing and rec["verdict_reasons"], rec["verdict_reasons"]
        assert any(m.split(".")[0] in text for m in missing), (missing, text)
    assert page.locator("[data-testid=dim-row]").count() == len(rec["dimensions"])
    shots(page, f"verdict-{state}")

"""The SPC and gauge-study views in Chromium: I-MR charts, histogram and indices equal to
the API's, a gauge R&R study created in the form, its ANOVA result shown (the AIAG
example: ndc 4)."""

from __future__ import annotations

import hashlib
import uuid
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest
from sqlalchemy import create_engine
from sqlalchemy.orm import Session

from gauge_data import AIAG_GRR, AIAG_NDC
from .conftest import sign_in
from sheetgauge.store.models import Measurement, Part, StoredImage

NOMINAL = 12.0


def _db(server):
    return create_engine(f"sqlite:///{server.data_dir / 'sheetgauge.db'}")


def _insert(server, part_id, values, *, version, t0, rejected=()):
    """Done records of the part as the pipeline leaves them (the view's input)."""
    ids = []
    with Session(_db(server)) as s:
        if s.get(Part, part_id) is None:
            s.add(Part(id=part_id, name=f"spc-{part_id[:6]}", version=version, source="json",
                       program={"name": "spc", "dimensions": [{"name": "D_hole", "kind": "diameter"}]}))
            s.flush()
        for i, v in enumerate(values):
            sha = hashlib.sha256(uuid.uuid4().bytes).hexdigest()
            s.add(StoredImage(sha256=sha, format="png", size_bytes=1, width=10, height=10, bit_depth=8, channels=1))
            s.flush()
            t = t0 + timedelta(minutes=i)
            m = Measurement(image_sha256=sha, image_width=10, image_height=10, units="mm", part_id=part_id,
                            part_version=version, status="done", created_at=t, finished_at=t, serial_number=f"Q{i}",
                            result={"dimensions": [{"name": "D_hole", "value": float(v), "nominal": NOMINAL,
                                                    "tol_lower": -0.05, "tol_upper": 0.05,
                                                    "pass": bool(abs(v - NOMINAL) <= 0.05)}]},
                            review={"decision": "rejected", "comment": "", "by": "qa", "at": t.isoformat()}
                            if i in rejected else None)
            s.add(m)
            s.flush()
            ids.append(m.id)
        s.commit()
    return ids


def test_spc_charts_and_a_gauge_rr_study(page, server, shots):
    part_id = uuid.uuid4().hex
    rng = np.random.default_rng(7)
    t0 = datetime(2026, 10, 1, 6, tzinfo=UTC)
    _insert(server, part_id, NOMINAL + rng.normal(0, 0.03, 12), version=1, t0=t0)
    vals = NOMINAL + 0.004 + rng.normal(0, 0.006, 40)
    vals[33] += 0.035  # a special cause: beyond 3 sigma
    _insert(server, part_id, vals, version=2, t0=t0 + timedelta(days=1), rejected=(5,))
    key = server.make_key("qa-spc", "qa")
    sign_in(page, server, key)
    page.goto(f"{server.url}/#/quality?part_id={part_id}&dimension=D_hole")
    page.wait_for_selector("[data-testid=spc-i-chart] canvas")
    page.wait_for_selector("[data-testid=spc-histogram] canvas")
    with server.client(key) as c:
        s = c.get("/spc", params={"part_id": part_id, "dimension": "D_hole"}).json()
    assert s["part_version"] == 2 and len(s["points"]) == 39 and s["excluded_rejected"] == 1
    assert page.inner_text("[data-testid=spc-n]") == "39"
    assert page.inner_text("[data-testid=spc-shown-version]") == "v2"
    assert page.inner_text("[data-testid=spc-cpk]") == f"{s['capability']['cpk']:.2f}"
    assert page.inner_text("[data-testid=spc-ppk]") == f"{s['capability']['ppk']:.2f}"
    assert "rule 1" in page.inner_text("[data-testid=spc-rules]")
    shots(page, "qa-spc-charts", full_page=True)  # the histogram is below the fold

    # a gauge R&R study: created in the form, its 90 readings tagged through the API
    page.goto(f"{server.url}/#/quality/studies")
    page.fill("[data-testid=study-name]", "R&R D_hole")
    page.select_option("[data-testid=study-kind]", "grr")
    page.fill("[data-testid=study-dimension]", "D_hole")
    page.fill("[data-testid=study-tolerance]", "0.1")
    page.click("[data-testid=study-create]")
    page.wait_for_selector("[data-testid=study-result-error]")
    sid = page.url.rsplit("/", 1)[1]
    grr_part = uuid.uuid4().hex
    n = 0
    with server.client(key) as c:
        for a, name in enumerate("ABC"):
            for t in range(3):
                ids = _insert(server, grr_part, [NOMINAL + 0.01 * v for v in AIAG_GRR[a][t]], version=1,
                              t0=t0 + timedelta(days=3, hours=n))
                n += 1
                for p, mid in enumerate(ids):
                    r = c.post(f"/studies/{sid}/entries", json={"measurement_id": mid, "part_label": str(p + 1),
                                                              "appraiser": name, "trial": t + 1})
                    assert r.status_code == 201, r.text
        st = c.get(f"/studies/{sid}").json()
    assert st["result"]["ndc"] == AIAG_NDC  # scaling the data does not change ndc
    page.reload()
    page.wait_for_selector("[data-testid=study-anova]")
    assert page.inner_text("[data-testid=study-ndc]") == str(AIAG_NDC)
    assert page.inner_text("[data-testid=study-grr]") == f"{st['result']['pct_tv']['grr']:.1f} %"
    assert page.locator("[data-testid=study-anova] tbody tr").count() == len(st["result"]["anova"])
    # the entry form offers the next trial of the part and appraiser it names (3 were made)
    assert page.input_value("[data-testid=entry-trial]") == "4"
    page.fill("[data-testid=entry-part]", "11")
    assert page.input_value("[data-testid=entry-trial]") == "1"
    page.fill("[data-testid=entry-part]", "1")
    shots(page, "qa-gauge-study")

"""The quick study's report in headless Chromium: figures decode, sections are all there, and the
RMSE, eigenvalue and ranking numbers on the page are those of ``results.json``.

Drives Chromium with the DevTools-pipe client of ``tests/test_report.py``; shares the quick
study run with ``tests/test_study.py`` (one run per test session).
"""

from __future__ import annotations

import json

import pytest

from quadlab.constants import ARCHITECTURES
from quadlab.studies.report import format_number
from quadlab.studies.study_report import ARCH_LABELS
from test_report import _INSPECT, DevToolsPipe, _chromium
from test_study import quick_study_dir

SECTIONS = [
    "comparison",
    "design",
    "steps",
    "bode",
    "robustness",
    "tuning",
    "estimation",
    "tracking",
    "computation",
    "differences",
    "run",
]

_RANKING = """[...document.querySelectorAll('ol[data-ranking] li')].map(li =>
  ({rank: li.dataset.rank, name: li.dataset.name, value: li.dataset.value}))"""


def _num(cell):
    return None if cell["value"] == "" else float(cell["value"])


@pytest.mark.browser
def test_study_report_in_headless_chromium(tmp_path_factory, tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("headless Chromium is not installed (apt-get install -y chromium)")
    out, _ = quick_study_dir(tmp_path_factory)
    doc = json.loads((out / "results.json").read_text())
    values = {u["unit_id"]: u["value"] for u in doc["units"]}

    (tmp_path / "profile").mkdir()
    browser = DevToolsPipe(exe, tmp_path / "profile", tmp_path / "chromium.log", timeout_s=60)
    try:
        session = browser.open((out / "report.html").resolve().as_uri(), width=1400, height=1000)
        facts = browser.evaluate(session, _INSPECT)
        ranking = browser.evaluate(session, _RANKING)
        shot = browser.screenshot(session, tmp_path / "report.png")
    finally:
        browser.close()

    assert facts["scripts"] == 0 and facts["resources"] == []  # self-contained
    assert facts["sections"] == SECTIONS
    images = facts["images"]
    assert len(images) >= 20
    for img in images:
        assert img["complete"] and img["naturalWidth"] > 0 and img["naturalHeight"] > 0, img
    shown = {img["figure"] for img in images}
    assert {"comparison", "bode", "trajectories"} <= shown
    assert {f"robustness-map-{a}" for a in ARCHITECTURES} <= shown

    # Table 7.32 beside ours: every number is the tracking unit's
    rows = facts["tables"]["rmse"]
    assert [r[0]["value"] for r in rows] == list(ARCHITECTURES)
    for row in rows:
        cells = {c["col"]: c for c in row}
        track = values[f"track-{cells['architecture']['value']}"]
        for key, axis in (("x_m", "x"), ("y_m", "y"), ("z_m", "z"), ("yaw_deg", "yaw")):
            assert _num(cells[f"rmse-{axis}"]) == track["rmse"][key]
            assert cells[f"rmse-{axis}"]["text"].rstrip("ab") == format_number(
                track["rmse"][key], 4
            )
            thesis = track["thesis_rmse"]
            assert _num(cells[f"thesis-{axis}"]) == (None if thesis is None else thesis[key])

    # the eigenvalue tables: ours and the thesis's, row by row, exactly as results.json
    for arch in ARCHITECTURES:
        rows = facts["tables"][f"eig-{arch}"]
        want = []
        for sub, d in values["design"][arch]["subsystems"].items():
            thesis = d["thesis_eigenvalues"]
            for i, (re, im) in enumerate(d["eigenvalues"]):
                t = (None, None) if thesis is None else tuple(thesis[i])
                want.append((sub, re, im, *t))
        got = []
        for row in rows:
            c = {cell["col"]: cell for cell in row}
            got.append(
                (
                    c["subsystem"]["value"],
                    _num(c["re"]),
                    _num(c["im"]),
                    _num(c["thesis-re"]),
                    _num(c["thesis-im"]),
                )
            )
        assert got == want, arch
        for row in rows:
            assert all(cell["align"] == "right" for cell in row if cell["col"] != "subsystem")

    # the ranking card is results.json's ranking, best first
    assert [r["name"] for r in ranking] == [
        ARCH_LABELS[r["architecture"]] for r in doc["study"]["ranking"]
    ]
    assert [float(r["value"]) for r in ranking] == [r["score"] for r in doc["study"]["ranking"]]
    png = shot.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and int.from_bytes(png[20:24], "big") > 5000

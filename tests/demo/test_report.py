"""The printed report says what the episode did, and where its skills came from."""

from __future__ import annotations

from demo.records import Report
from demo.report import format_report


def test_the_report_names_skill_files_that_replaced_taught_skills() -> None:
    report = Report(seed=3, scene="demo", bin_side="right", planner="via", clamps=7, placed=7)
    assert "skills from files" not in format_report(report)
    report.skill_files = {"pick": "/tmp/pick.npz"}
    lines = format_report(report).splitlines()
    assert lines[1] == "skills from files: pick = /tmp/pick.npz"
    assert lines[-1].startswith("placed 7 of 7 clamps in the bin in 0 attempts")
    assert report.to_dict()["skill_files"] == {"pick": "/tmp/pick.npz"}

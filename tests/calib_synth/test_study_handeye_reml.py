"""The handeye-reml study on one small case: its rows, its ratios against the truth and its table."""

from __future__ import annotations

from calib_synth.studies import handeye_reml as hr


def test_one_case_per_mount_estimates_a_large_robot_error_at_its_size():
    """0.5 deg / 5 mm per axis, 12 stations, one cell per mount: every estimate within 0.8-1.25 of
    the cell's true robot error, the warning fired, and the table holds every row."""
    data = hr.handeye_reml([(0.5, 5.0)], [12], cells=1)
    assert [(r["mount"], r["stations"], r["deg"], r["mm"]) for r in data["rows"]] == \
        [("eye-in-hand", 12, 0.5, 5.0), ("eye-to-hand", 12, 0.5, 5.0)]
    for row in data["rows"]:
        rec = row["cells"][0]
        assert 0.3 < rec["truth_deg"] < 0.7 and 3.0 < rec["truth_mm"] < 7.0
        for est in hr.ESTIMATES:
            assert row[est]["median"] == rec[est]
            assert all(0.8 < v < 1.25 for v in rec[est]), (row["mount"], est, rec[est])
        assert row["warned"] == 1.0
    table = hr.handeye_reml_table(data)
    assert table.count("\n| eye-") == 2 and "| eye-to-hand | 12 | 0.5, 5 |" in table

"""The handeye-auto study: the 747ed92 rule from the checks, and the rows on two small cases."""

from __future__ import annotations

from calib_synth.studies import handeye_auto as ha


def test_rule_747ed92_needs_every_check_and_a_px_no_worse():
    ok = {"structure_p": 0.5, "structure_level": 0.25, "disagreement": 1.0, "loo_rms_px": 1.00,
          "loo_exact_rms_px": 1.01}
    assert ha.rule_747ed92(ok) == "estimated"
    assert ha.rule_747ed92({**ok, "loo_rms_px": 1.02}) == "exact+robot"   # a hair worse: set aside then
    assert ha.rule_747ed92({**ok, "structure_p": 0.1}) == "exact+robot"
    assert ha.rule_747ed92({**ok, "disagreement": 3.5}) == "exact+robot"


def test_rows_on_one_cell_each():
    """Seed 0, 12 stations, eye-to-hand: independent errors keep the MAP, the smooth errors the
    robot-exact estimate (both rules agree there), and the table names both."""
    data = ha.handeye_auto(1, [12], ["eye-to-hand"], ["independent", "kinematic"])
    rows = {r["kind"]: r for r in data["rows"]}
    assert rows["independent"]["estimated"] == 1.0 and rows["independent"]["estimated_747ed92"] == 1.0
    assert rows["kinematic"]["estimated"] == 0.0 and rows["kinematic"]["structure"] == 1.0
    assert rows["kinematic"]["records"][0]["model"] == "exact+robot"
    assert rows["independent"]["rotation_deg_median"] < rows["kinematic"]["rotation_deg_median"]
    table = ha.handeye_auto_table(data)
    assert "| independent | eye-to-hand | 12 | 1.00 | 1.00 |" in table
    assert "| kinematic | eye-to-hand | 12 | 0.00 | 0.00 | 1.00 |" in table

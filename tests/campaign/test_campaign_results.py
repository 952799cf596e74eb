"""Table columns, CSV round trip, optional Parquet, per-law summary and paired deltas."""

import json
import math

import pytest

from mavpilot.campaign import results


def row(law, index, err, crashed=False, status="ok", outcome="nominal"):
    r = {"run_id": f"{law}-{index:04d}", "law": law, "index": index, "seed": 10 + index, "status": status,
         "failure": "none", "failsafe_outcome": outcome, "crashed": crashed, "crash_reason": "", "error": "",
         "factors": {"wind.gusts_max_m_s": 0.1 * index}, "params_clipped": [], "messages": ["Armed"],
         "wall_time_s": 1.0, "worker": "h:1",
         "metrics": {} if status != "ok" else {"hover_err_h_rms_m": err, "settle_time_pos_1m_s": math.nan}}
    return results.flatten(r)


ROWS = [row("a", 0, 1.0), row("b", 0, 0.5), row("a", 1, 2.0), row("b", 1, 3.0),
        row("a", 2, 3.0, crashed=True, outcome="crashed"), row("b", 2, 0.0, status="failed", outcome="error")]


def test_summary_statistics_crash_rate_and_pairs():
    s = results.summarize(ROWS, ["a", "b"])
    a, b = s["laws"]["a"], s["laws"]["b"]
    assert (a["n_runs"], a["n_ok"], a["n_failed"]) == (3, 3, 0) and b["n_failed"] == 1
    assert a["crash_rate"] == pytest.approx(1 / 3) and b["crash_rate"] == 0.0
    assert a["metrics"]["hover_err_h_rms_m"]["median"] == 2.0
    assert a["metrics"]["hover_err_h_rms_m"]["p95"] == pytest.approx(2.9)
    assert a["metrics"]["settle_time_pos_1m_s"]["n_nan"] == 3  # never settled: counted, not averaged
    assert a["failsafe_outcomes"] == {"crashed": 1, "nominal": 2}
    pair = s["paired"]["b_vs_a"]["hover_err_h_rms_m"]
    assert pair["n_pairs"] == 2 and pair["median_delta"] == pytest.approx(0.25)  # deltas -0.5 and +1.0
    assert pair["frac_better"] == 0.5
    assert "b_vs_a" in results.format_summary(s)
    json.dumps(results.jsonable(s), allow_nan=False)  # strict JSON after NaN -> null


def test_csv_round_trip_keeps_columns_and_full_precision(tmp_path):
    path = results.write_csv(ROWS, tmp_path / "r.csv")
    back = results.read_csv(path)
    cols = list(back[0])
    assert cols[:4] == ["run_id", "law", "index", "seed"]
    assert cols.index("wind.gusts_max_m_s") < cols.index("hover_err_h_rms_m")
    assert float(back[2]["wind.gusts_max_m_s"]) == 0.1 * 1  # repr keeps every digit
    assert back[5]["hover_err_h_rms_m"] == "nan" and back[5]["status"] == "failed"


def test_parquet_is_optional(tmp_path):
    try:
        import pyarrow.parquet as pq
    except ImportError:
        assert results.write_parquet(ROWS, tmp_path / "r.parquet") is None
        return
    path = results.write_parquet(ROWS, tmp_path / "r.parquet")
    t = pq.read_table(path)
    assert t.num_rows == 6 and "hover_err_h_rms_m" in t.column_names

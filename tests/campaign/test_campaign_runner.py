"""Campaigns through the local process pool with the real fly(): table, artefacts, summary,
plots, failure recording, Ctrl-C and resume."""

import json
import math

import pytest

from mavpilot.campaign.plan import flight_seed
from mavpilot.campaign.results import read_csv
from mavpilot.campaign.runner import run_campaign
from mavpilot.campaign.spec import parse_spec

SPEC = {"name": "small", "vehicle": "heli", "laws": ["cascaded", "lqg"], "scenario": "hover", "runs": 3,
        "base_seed": 7, "duration_s": 12.0, "measure_from_s": 4.0,
        "vary": {"gusts_max_m_s": {"uniform": [0.0, 1.5]}, "wind_from_deg": {"uniform": [0, 360]}}}
BAD_SEED = flight_seed(7, 1)


def flaky_fly(vehicle, law, scenario, duration_s=None, seed=1, noise=True, param_overrides=None):
    """The real flight, except that run 1 raises (to check failure recording)."""
    if seed == BAD_SEED:
        raise RuntimeError("injected failure")
    from sitl.fly import fly

    return fly(vehicle, law, scenario, duration_s, seed, noise, param_overrides)


def same_row(a, b):
    """Rows equal in every column but wall time and worker (NaN equals NaN)."""
    keys = set(a) | set(b)
    keys -= {"wall_time_s", "worker"}
    return all(a.get(k) == b.get(k) or (isinstance(a.get(k), float) and isinstance(b.get(k), float)
                                        and math.isnan(a[k]) and math.isnan(b[k])) for k in keys)


@pytest.fixture(scope="module")
def pool_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool")
    return run_campaign(parse_spec(SPEC), out, workers=2)


def test_pool_campaign_writes_table_artefacts_summary_and_plots(pool_campaign):
    out = pool_campaign.out_dir
    rows = read_csv(out / "results.csv")
    assert [r["run_id"] for r in rows] == ["cascaded-0000", "lqg-0000", "cascaded-0001", "lqg-0001",
                                           "cascaded-0002", "lqg-0002"]
    assert all(r["status"] == "ok" and r["failsafe_outcome"] == "nominal" for r in rows)
    assert rows[0]["seed"] == rows[1]["seed"] == str(flight_seed(7, 0))
    for col in ("wind.gusts_max_m_s", "wind.direction_from_deg", "hover_err_h_rms_m", "pos_err_m_max_n",
                "settle_time_pos_1m_s", "crashed", "wall_time_s"):
        assert col in rows[0]
    for r in rows:
        assert 0.0 < float(r["hover_err_h_rms_m"]) < 2.0  # a hover in light gusts stays within metres
        m = json.loads((out / "runs" / r["run_id"] / "metrics.json").read_text())
        assert m["metrics"]["hover_err_h_rms_m"] == pytest.approx(float(r["hover_err_h_rms_m"]), rel=1e-12)
    s = json.loads((out / "summary.json").read_text())
    assert set(s["laws"]) == {"cascaded", "lqg"} and s["laws"]["lqg"]["n_ok"] == 3
    assert s["laws"]["cascaded"]["crash_rate"] == 0.0
    med = s["laws"]["cascaded"]["metrics"]["hover_err_h_rms_m"]["median"]
    assert med == pytest.approx(sorted(float(r["hover_err_h_rms_m"]) for r in rows[::2])[1])
    assert s["paired"]["lqg_vs_cascaded"]["hover_err_h_rms_m"]["n_pairs"] == 3
    for png in ("hover_error", "settle_time", "failsafe_outcomes", "law_comparison"):
        assert (out / f"{png}.png").stat().st_size > 10_000


def test_same_spec_same_metrics(pool_campaign, tmp_path):
    # A second campaign with one worker, in a different completion order, gives identical numbers.
    again = run_campaign(parse_spec(SPEC), tmp_path, workers=1, plots=False)
    for a, b in zip(pool_campaign.rows, again.rows):
        assert same_row(a, b)


def test_a_failing_run_is_recorded_and_the_others_finish(tmp_path):
    spec = parse_spec({**SPEC, "laws": ["lqg"]})
    out = run_campaign(spec, tmp_path, workers=2, flight=flaky_fly, plots=False)
    status = {r["run_id"]: (r["status"], r["error"]) for r in out.rows}
    assert status["lqg-0001"] == ("failed", "RuntimeError: injected failure")
    assert status["lqg-0000"][0] == status["lqg-0002"][0] == "ok"
    assert out.summary["laws"]["lqg"]["n_failed"] == 1 and out.n_failed == 1
    m = json.loads((tmp_path / "runs" / "lqg-0001" / "metrics.json").read_text())
    assert "injected failure" in m["traceback"]


def test_interrupt_keeps_finished_rows_and_resume_completes(tmp_path):
    spec = parse_spec({**SPEC, "laws": ["cascaded"]})

    def stop_after_first(n_done, n_total, res):
        raise KeyboardInterrupt

    first = run_campaign(spec, tmp_path, workers=1, progress=stop_after_first, plots=False)
    assert first.interrupted and len(first.rows) == 1
    assert json.loads((tmp_path / "summary.json").read_text())["interrupted"] is True
    assert len(read_csv(tmp_path / "results.csv")) == 1
    done_id = first.rows[0]["run_id"]
    flown = []
    second = run_campaign(spec, tmp_path, workers=1, resume=True, plots=False,
                          progress=lambda n, t, r: flown.append(r["run_id"]))
    assert not second.interrupted and len(second.rows) == 3
    assert done_id not in flown and len(flown) == 2
    assert not math.isnan(second.rows[2]["hover_err_h_rms_m"])

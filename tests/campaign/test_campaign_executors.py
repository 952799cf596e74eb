"""The same small campaign through the process pool and a local Ray instance: same rows,
identical metrics, failures recorded on both."""

import math

import pytest

from mavpilot.campaign.plan import flight_seed
from mavpilot.campaign.runner import run_campaign
from mavpilot.campaign.spec import parse_spec

ray = pytest.importorskip("ray")

SPEC = {"name": "exec", "vehicle": "heli", "laws": ["cascaded", "lqg"], "scenario": "hover", "runs": 3,
        "base_seed": 99, "duration_s": 12.0, "measure_from_s": 4.0,
        "vary": {"gusts_max_m_s": {"uniform": [0.5, 1.5]}, "sensor_noise_scale": {"uniform": [0.5, 1.2]},
                 "failures": {"probability": 0.5, "kinds": ["gps_glitch"], "start_s": [5.0, 8.0]}}}
BAD_SEED = flight_seed(99, 2)


def flaky_fly(vehicle, law, scenario, duration_s=None, seed=1, noise=True, param_overrides=None):
    """The real flight, except that run 2 raises."""
    if seed == BAD_SEED:
        raise ValueError("injected failure")
    from sitl.fly import fly

    return fly(vehicle, law, scenario, duration_s, seed, noise, param_overrides)


def comparable(rows):
    out = []
    for r in rows:
        out.append({k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in r.items() if k not in ("wall_time_s", "worker")})
    return out


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    spec = parse_spec(SPEC)
    pool = run_campaign(spec, tmp_path_factory.mktemp("pool"), workers=2, flight=flaky_fly, plots=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = run_campaign(spec, tmp_path_factory.mktemp("ray"), ray_address="auto", flight=flaky_fly)
    finally:
        ray.shutdown()
    return pool, on_ray


def test_ray_and_pool_give_identical_rows(both):
    pool, on_ray = both
    assert len(on_ray.rows) == 6 and on_ray.summary["executor"] == "ray:auto"
    assert comparable(pool.rows) == comparable(on_ray.rows)
    ok = [r for r in on_ray.rows if r["status"] == "ok"]
    assert len(ok) == 4 and all(0.0 < r["hover_err_h_rms_m"] < 3.0 for r in ok)
    assert {r["failure"] for r in on_ray.rows} <= {"none", "gps_glitch"}
    assert (on_ray.out_dir / "law_comparison.png").exists()


def test_failures_are_recorded_on_ray(both):
    _, on_ray = both
    failed = {r["run_id"]: r["error"] for r in on_ray.rows if r["status"] != "ok"}
    assert failed == {"cascaded-0002": "ValueError: injected failure", "lqg-0002": "ValueError: injected failure"}
    assert on_ray.summary["laws"]["lqg"]["n_failed"] == 1
    assert not ray.is_initialized()  # the test's instance was shut down, not left running


def test_local_address_starts_and_stops_its_own_instance(tmp_path):
    spec = parse_spec({**SPEC, "laws": ["lqg"], "runs": 1, "vary": {}})
    out = run_campaign(spec, tmp_path, ray_address="local", workers=2, plots=False)
    assert [r["status"] for r in out.rows] == ["ok"] and not ray.is_initialized()

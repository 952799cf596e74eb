"""``mavpilot campaign``: light import, errors naming the key, a small run end to end."""

import json
import subprocess
import sys

from mavpilot.cli import main


def test_cli_module_imports_no_numpy_or_ray():
    code = "import sys, mavpilot.campaign.cli; print('numpy' in sys.modules, 'ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_bad_spec_is_a_cli_error(tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text('name = "x"\nvehicle = "heli"\nscenario = "hover"\nruns = 1\n[vary]\ngusts = 1.0\n')
    assert main(["campaign", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert "vary: unknown factor(s) ['gusts']" in capsys.readouterr().err


def test_small_campaign_end_to_end(tmp_path, capsys):
    spec = tmp_path / "c.toml"
    spec.write_text('name = "cli"\nvehicle = "heli"\nlaws = ["lqg"]\nscenario = "hover"\nruns = 2\n'
                    'base_seed = 3\nmeasure_from_s = 3.0\n[vary]\ngusts_max_m_s = { uniform = [0, 1] }\n')
    rc = main(["campaign", str(spec), "--out", str(tmp_path / "o"), "--duration", "8", "--runs", "2",
               "--workers", "2", "--no-plots", "--json", "-q"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["laws"]["lqg"]["n_ok"] == 2 and summary["n_planned"] == 2
    assert (tmp_path / "o" / "results.csv").read_text().count("\n") == 3

"""The cruise trial really changes the speed, per worker, and says what is wrong with bad input."""

import json
import re

import pytest

from twin.experiments import cruise_trial
from twin.protocol.config import RunConfig


def _means(out: str) -> dict[float, float]:
    power = {}
    for line in out.split("means per cruise")[1].splitlines():
        m = re.match(r"cruise (\S+) .* power_pct (\S+)", line)
        if m:
            power[float(m.group(1))] = float(m.group(2))
    return power


def test_a_faster_cruise_draws_more_power_per_second(tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    config = RunConfig(scenario="ideal", pfddr=False, seed=3)
    (runs / "a.json").write_text(json.dumps({"config": config.to_dict()}))
    assert (
        cruise_trial.main(
            [
                "--runs",
                str(runs),
                "--duration",
                "12",
                "--seeds",
                "1",
                "--workers",
                "1",
                "--cruise",
                "0.3",
                "1.0",
                "--experiments",
                "ideal:0:0",
            ]
        )
        == 0
    )
    power = _means(capsys.readouterr().out)
    # a wheel's draw is proportional to its commanded share; sensing's is not, and robots wait
    # their turn in the zone's aisle: at the same run, clearly more, not 3.3 times more
    assert power[1.0] > 1.4 * power[0.3] > 0


def test_bad_arguments_name_the_field_and_the_range(capsys):
    with pytest.raises(SystemExit):
        cruise_trial.main(["--cruise", "1.5"])
    assert "outside 0.05..1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cruise_trial.main(["--experiments", "sensor-5"])
    assert "SCENARIO:FAULTY:PFDDR" in capsys.readouterr().err


def test_an_experiment_with_no_stored_run_is_an_error(tmp_path):
    with pytest.raises(SystemExit, match="no stored run"):
        cruise_trial.stored_configs(tmp_path, [("sensor", 5, True)], 1)

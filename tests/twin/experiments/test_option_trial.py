"""The option trial's own parts: ``--set FIELD=VALUE`` typed and checked by the field's rules,
and the sensor dc pooled over detections (its runs: tests/system/test_fix_links.py)."""

from __future__ import annotations

import argparse
import math

import pytest

from twin.experiments.option_trial import _pooled_sensor_dc, _setting


def test_a_setting_is_typed_as_its_field_and_checked_by_its_rules():
    assert _setting("handshake_states=averaged") == ("handshake_states", "averaged")
    assert _setting("threshold_dc=0.25") == ("threshold_dc", 0.25)
    assert _setting("robots=7") == ("robots", 7)
    assert _setting("pfddr=false") == ("pfddr", False)
    with pytest.raises(argparse.ArgumentTypeError, match="handshake_states: must be one of"):
        _setting("handshake_states=often")
    with pytest.raises(argparse.ArgumentTypeError, match="FIELD one of"):
        _setting("handshakes=averaged")
    with pytest.raises(argparse.ArgumentTypeError, match="robots"):
        _setting("robots=many")


def test_the_pooled_sensor_dc_weighs_each_run_by_its_detections():
    group = [
        {"sensor_dc": 0.1, "sensor_detections": 3},
        {"sensor_dc": 0.2, "sensor_detections": 1},
        {"sensor_dc": math.nan, "sensor_detections": 0},
    ]
    assert _pooled_sensor_dc(group) == pytest.approx(0.125)
    assert math.isnan(_pooled_sensor_dc([{"sensor_dc": math.nan, "sensor_detections": 0}]))

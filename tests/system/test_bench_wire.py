"""The wire's bench (issue 16): ``python -m bench.wire`` times encoding and decoding of each
message class over a real run's messages; here on a second of a run, to show that it runs and
that what it times round-trips; the figures go in docs/performance.md."""

from __future__ import annotations

import pytest

from bench import wire as bench_wire
from twin.protocol import wire


def test_the_wire_bench_times_every_message_a_run_makes(capsys):
    assert bench_wire.main(["--seconds", "1", "--repeat", "10"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in lines[2:]]
    assert names == ["SenseFrame", "Act", "Peer", "AgentState", "WorldState"]
    for line in lines[2:]:
        size, enc, dec, raw = (float(x) for x in line.split()[1:])
        assert size > 50 and enc > 0 and dec > 0 and raw > 0


def test_the_messages_are_a_real_runs():
    msgs = bench_wire.real_messages(1.0)
    frames = msgs[wire.SenseFrame]
    assert len(frames) == 5 * 100 and {f.robot for f in frames} == {1, 2, 3, 4, 5}
    assert len(msgs[wire.Peer]) == len(msgs[wire.AgentState]) == 5 * 10
    assert [w.t for w in msgs[wire.WorldState]] == pytest.approx([0.1 * k for k in range(1, 11)])


@pytest.mark.parametrize("bad", [["--seconds", "0"], ["--repeat", "5"]])
def test_bad_arguments_name_the_flag_and_the_range(bad, capsys):
    with pytest.raises(SystemExit):
        bench_wire.main(bad)
    assert f"{bad[0]}: must be in [" in capsys.readouterr().err

"""benchmarks.throughput: one table whose figures are ratios to peers measured in the same run."""

from __future__ import annotations

import json

import pytest

from benchmarks import throughput


@pytest.fixture(scope="module")
def table():
    return throughput.measure(repeats=3, scale=0.002, resets=2)


def test_every_figure_is_a_ratio_to_its_peer_of_the_same_run(table):
    rows, _ = table
    by_name = {r.name: r for r in rows}
    cartpole = by_name["CartPole-v1, single env, random"].rate
    single = by_name["MCAWaypoint-v0, single env, random"]
    assert single.peer == "CartPole-v1" and single.ratio == pytest.approx(single.rate / cartpole)
    assert single.goal == 0.2 and single.met == (single.ratio >= 0.2)
    batch = by_name["native batch of 1024, numpy, fresh layouts"]
    assert batch.goal == 6.0 and batch.ratio == pytest.approx(batch.rate / cartpole)
    assert by_name["native batched formation, 1,024 formations"].rate is None  # not built: no number made up
    for row in rows:
        assert row.rate is None or row.rate > 0, row


def test_the_reset_cost_is_reported_per_env_id(table):
    _, costs = table
    assert set(costs) == set(throughput.WAYPOINT_VARIANTS) and all(c > 0 for c in costs.values())


def test_the_command_prints_the_table_and_writes_json(tmp_path, capsys):
    out = tmp_path / "t.json"
    assert throughput.main(["--scale", "0.002", "--resets", "1", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "native batch of 1024, numpy, fresh layouts" in text and "reset with a fresh layout" in text
    data = json.loads(out.read_text())
    assert data["repeats"] == 3 and {"name", "rate", "ratio", "goal", "met"} <= set(data["rows"][1])


@pytest.mark.parametrize("argv, field", [(["--repeats", "2"], "repeats"), (["--scale", "0"], "scale")])
def test_bad_settings_are_one_error_naming_the_field(argv, field, capsys):
    with pytest.raises(SystemExit) as exc:
        throughput.main(argv)
    assert exc.value.code == 2 and field in capsys.readouterr().err

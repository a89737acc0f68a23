"""results.csv, the statistics over trials and the figures."""

import pytest

from moomdp.app.plotting import plot_curves, reference_curves
from moomdp.core.results import Row, mean_ci, read_results, t_quantile, write_results
from moomdp.domains.goldmine import GoldmineDomain
from moomdp.domains.predator_prey import PredatorPrey


def test_confidence_interval_uses_students_t():
    mean, half = mean_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    assert mean == 3.0
    assert half == pytest.approx(2.7764 * 1.5811388 / 5**0.5, rel=1e-4)
    assert t_quantile(69) == pytest.approx(1.99495, abs=1e-4)  # 70 trials
    assert t_quantile(9) == pytest.approx(2.26216, abs=1e-3)  # 10 trials
    assert mean_ci([7.0]) == (7.0, 0.0)


def test_results_round_trip_sorted(tmp_path):
    rows = [Row("dooq", 1, 100, 12, 600.0, 380.5, 10.0), Row("dooq", 0, 200, 9, 600.0, 400.25, 20.5)]
    write_results(tmp_path / "r.csv", rows)
    text = (tmp_path / "r.csv").read_text().splitlines()
    assert text[0] == "algorithm,trial,episode,steps,return,discounted_return,qtable_entries"
    assert text[1] == "dooq,0,200,9,600.0,400.25,20.5"
    assert read_results(tmp_path / "r.csv") == sorted(rows)


def test_each_domains_reference_data_ships_with_the_package():
    ref = reference_curves(GoldmineDomain.reference)
    dooq = dict((ep, (m, c, n)) for ep, m, c, n in ref["discounted_return"]["dooq"])
    assert dooq[5000] == (393.752, 11.9299, 70)
    assert sorted(ref) == ["discounted_return", "qtable_entries", "steps"]
    assert sorted(ref["steps"]) == ["dooq", "dql", "maql", "saql"]
    ref = reference_curves(PredatorPrey.reference)
    assert sorted(ref) == ["qtable_entries", "steps"]
    assert sorted(ref["steps"]) == ["dooq", "dql", "maql", "random", "saql"]  # their Dummy
    dooq = dict((ep, (m, c, n)) for ep, m, c, n in ref["steps"]["dooq"])
    assert dooq[1500] == (63.119, 1.137, 250) and len(dooq) == 301


def test_plot_writes_a_png(tmp_path):
    rows = [Row("dooq", t, e, 10 + t, 600.0, 300.0 + e / 100 + t, 5.0) for t in range(3) for e in (100, 200)]
    for reference in (None, GoldmineDomain.reference, PredatorPrey.reference):
        plot_curves(rows, tmp_path / "f.png", reference=reference)
        assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

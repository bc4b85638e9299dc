"""A small sample of the simulator's seed survey (`make simseeds`, bench/simseeds.py) inside `make test`."""

from __future__ import annotations


def test_seed_lists_and_the_bar_per_seed(bench):
    survey = bench('simseeds')
    assert survey.seeds_from('1-3,17') == [1, 2, 3, 17]
    rows = [(case, 5, {'trapezoidal': 30.0 if case <= 12 else -40.0, 'kalman': 1.0}) for case in range(1, 17)]
    row = survey.seed_row(5, rows)
    assert row['trapezoidal_over'] == 12 and row['trapezoidal_median_pct'] == 30.0 and row['meets_bar']
    rows[12] = (13, 5, {'trapezoidal': -40.0, 'kalman': -8.5})
    row = survey.seed_row(5, rows)
    assert row['worst_case'] == 13 and row['worst_pct'] == -8.5 and not row['meets_bar']
    assert '**not met**' in survey.table([row])


def test_one_simulated_case_through_the_survey(bench):
    """The survey's own path on one fast case at one seed: a row with both methods' errors."""
    survey = bench('simseeds')
    case, seed, errors = survey.run_case((2, 3))
    assert (case, seed) == (2, 3) and set(errors) == {'trapezoidal', 'kalman'}
    assert abs(errors['kalman']) < 8.0 and errors['trapezoidal'] != errors['kalman']

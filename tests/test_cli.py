"""The `sonarnav` command's arguments: a number out of range is refused by name, before
anything starts."""

import pytest

from sonarnav.tools import cli


@pytest.mark.parametrize("argv, said", [
    (["sim", "paper-static", "--out", "o", "--speed", "-1"], "argument --speed: must be above 0 and at most 1000, not -1"),
    (["sim", "paper-static", "--out", "o", "--speed", "nan"], "argument --speed: must be above 0"),
    (["sim", "paper-static", "--out", "o", "--speed", "fast"], "argument --speed: 'fast' is not a number"),
    (["study", "montecarlo", "--out", "o", "--runs", "0"], "argument --runs: must be at least 1, not 0"),
    (["study", "montecarlo", "--out", "o", "--workers", "1.5"], "argument --workers: '1.5' is not an integer"),
    (["bench", "--keep-up-runs", "0"], "argument --keep-up-runs: must be at least 1, not 0"),
    (["bench", "--keep-up-speed", "2000"], "argument --keep-up-speed: must be above 0 and at most 1000, not 2000"),
])
def test_a_number_out_of_range_is_refused_by_name(argv, said, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    assert said in capsys.readouterr().err


def test_the_speed_bound_is_the_plants():
    from sonarnav.services.plant.service import MAX_SPEED

    from sonarnav.tools.commands.options import SPEED_MAX

    assert SPEED_MAX == MAX_SPEED


def test_numbers_in_range_are_taken():
    args = cli._parser().parse_args(["bench", "--keep-up-runs", "10", "--keep-up-speed", "8"])
    assert args.keep_up_runs == 10 and args.keep_up_speed == 8.0
    assert cli._parser().parse_args(["sim", "paper-static", "--out", "o", "--speed", "1000"]).speed == 1000.0

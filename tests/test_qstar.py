"""The Q*_D finder (taisph.campaign.qstar): bracketing + batched bisection on synthetic outcome functions with
a known threshold, the interpolation through a sweep's points, the Benz & Asphaug (1999) fit, bad input."""

import math

import pytest

from taisph.campaign.qstar import (
    BA99_TABLE,
    QStarError,
    ba99_qstar,
    find_threshold,
    four_digits,
    qstar_from_points,
)
from taisph.cli import main
from taisph.errors import ConfigError
from tests.test_parallel import TINY


def _smooth(x_star: float, steep: float = 3.0):
    """M_lr/M_t = 1 / (1 + (x/x*)^steep): exactly 1/2 at x*, decreasing."""
    calls = []

    def evaluate(xs):
        calls.append(list(xs))
        return [1.0 / (1.0 + (x / x_star) ** steep) for x in xs]
    return evaluate, calls


@pytest.mark.parametrize("x_star, lo, hi", [(0.137, 0.05, 0.4),     # inside the starting range
                                            (3.7, 0.05, 0.4),       # above it: the range grows upwards
                                            (0.0071, 0.05, 0.4)])   # below it: downwards
@pytest.mark.parametrize("per_round", [1, 3])
def test_finds_a_known_threshold_within_its_bracket(x_star, lo, hi, per_round):
    evaluate, calls = _smooth(x_star)
    br = find_threshold(evaluate, lo, hi, per_round=per_round, rel_width=0.02, max_rounds=30)
    assert br.converged and br.monotone
    assert br.x_lo < x_star <= br.x_hi                       # the threshold is inside the stated bracket
    assert br.x_hi / br.x_lo - 1.0 <= 0.02
    assert br.f_lo > 0.5 >= br.f_hi
    assert abs(math.log(br.x_estimate / x_star)) < math.log(br.x_hi / br.x_lo)
    assert all(len(c) <= max(per_round, 2) for c in calls)   # batches of at most per_round runs (first: both ends)
    assert br.rounds == len(calls)


def test_more_runs_per_round_need_fewer_rounds():
    rounds = []
    for k in (1, 2, 4):
        evaluate, _ = _smooth(0.137)
        rounds.append(find_threshold(evaluate, 0.01, 1.0, per_round=k, rel_width=0.01, max_rounds=50).rounds)
    assert rounds[0] > rounds[1] > rounds[2]


def test_a_step_outcome_and_rounded_points():
    """A sharp transition (a step at x*) with the 4-digit rounding the runs use."""
    x_star = 0.12345

    def evaluate(xs):
        return [0.9 if x < x_star else 0.1 for x in xs]
    br = find_threshold(evaluate, 0.05, 0.4, per_round=2, rel_width=0.001, max_rounds=40, round_values=four_digits)
    assert br.x_lo < x_star <= br.x_hi
    assert all(float(f"{x:.4g}") == x for x, _ in br.evaluations)


def test_no_crossing_is_an_error_naming_the_range():
    with pytest.raises(QStarError, match="no crossing"):
        find_threshold(lambda xs: [0.9 for _ in xs], 1.0, 2.0, max_expansions=2)
    with pytest.raises(ConfigError):
        find_threshold(lambda xs: [0.9 for _ in xs], 2.0, 1.0)


def test_interpolation_through_sweep_points():
    # f linear in log Q with f = 1/2 at Q* = 300: any two points either side give Q* back exactly
    def f(q):
        return 0.5 - 0.2 * math.log(q / 300.0)
    qs = [50.0, 120.0, 250.0, 410.0, 900.0]
    res = qstar_from_points(qs, [f(q) for q in qs])
    assert res.q_lo == 250.0 and res.q_hi == 410.0 and res.monotone
    assert res.q_star == pytest.approx(300.0, rel=1e-12)
    with pytest.raises(QStarError, match="do not cross"):
        qstar_from_points([1.0, 2.0], [0.9, 0.8])
    noisy = qstar_from_points(qs + [2000.0], [f(q) for q in qs] + [0.7])
    assert not noisy.monotone and noisy.q_lo == 250.0


def test_ba99_fit():
    """Benz & Asphaug (1999) Eq. 6 with Table III: cgs fit, J/kg out (1 erg/g = 1e-4 J/kg)."""
    q0, a, b_coef, b, rho = BA99_TABLE[("basalt", 3.0)]
    assert ba99_qstar(0.01) == pytest.approx((q0 + b_coef * rho) * 1e-4)        # R = 1 cm
    assert ba99_qstar(1.0) == pytest.approx((q0 * 100 ** a + b_coef * rho * 100 ** b) * 1e-4)
    # the minimum of the curve (the weakest bodies) lies at a few hundred metres for basalt (BA99: ~300 m diameter)
    radii = [10 ** (k / 20) for k in range(-40, 100)]
    r_min = min(radii, key=ba99_qstar)
    assert 50.0 < r_min < 400.0
    with pytest.raises(ConfigError):
        ba99_qstar(1.0, "basalt", 4.0)


def test_qstar_cli_bad_input_is_one_line(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text(TINY.replace("ANGLE", "0.0"))
    for argv, word in ((["qstar", str(scen), "--vary-projectile", "radius", "--range", "2,1"], "--range"),
                       (["qstar", str(scen), "--vary-projectile", "radius", "--range", "a"], "--range"),
                       (["qstar", str(scen), "--range", "1,2"], "--vary-projectile"),
                       (["qstar", "--from-sweep", str(tmp_path)], "outcomes.csv"),
                       # it ran every point of the first round before each one failed on the name
                       (["qstar", str(scen), "--vary-projectile", "radius", "--range", "1,2", "--target", "nobody",
                         "--scheduler", "tcp://127.0.0.1:9"], "--target = 'nobody'")):
        assert main(argv + ["--out", str(tmp_path / "q")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0]
        assert not (tmp_path / "q").exists()

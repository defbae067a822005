"""Sets: signed distances by hand and against brute-force geometry; the config reader."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from reference import PAPER_FAILURE_CONFIG

from deepra.sets import Box, Complement, Intersection, Union, parse_number, set_from_config

PI = math.pi


def t(*rows):
    return torch.tensor(rows, dtype=torch.float64)


def circle_distance(a, b):
    """Shortest angular distance between angles a and b (numpy)."""
    d = np.mod(np.asarray(a) - np.asarray(b), 2 * np.pi)
    return np.minimum(d, 2 * np.pi - d)


# --- Box --------------------------------------------------------------------------------------
def test_box_inside_is_distance_to_nearest_face():
    box = Box((0.0, -1.0), (2.0, 3.0))
    sd = box.signed_distance(t([1.0, 1.0], [0.5, 2.9], [0.0, 0.0], [2.0, 3.0]))
    np.testing.assert_allclose(sd.numpy(), [1.0, 0.1, 0.0, 0.0], atol=1e-12)
    assert box.contains(t([1.0, 1.0], [2.0, 3.0])).tolist() == [True, True]


def test_box_outside_is_minus_largest_violation():
    box = Box((0.0, -1.0), (2.0, 3.0))
    sd = box.signed_distance(t([3.0, 1.0], [-0.5, 4.0], [5.0, -3.0], [1.0, -1.5]))
    np.testing.assert_allclose(sd.numpy(), [-1.0, -1.0, -3.0, -0.5], atol=1e-12)
    assert not box.contains(t([3.0, 1.0])).any()


def test_box_matches_brute_force_linf_signed_distance():
    rng = np.random.default_rng(0)
    lo, hi = np.array([-1.0, 0.5, -2.0]), np.array([1.0, 2.0, 0.0])
    box = Box(tuple(lo), tuple(hi))
    x = rng.uniform(-4, 4, (2000, 3))
    inside = ((x >= lo) & (x <= hi)).all(-1)
    # inside: distance to the nearest face; outside: L-inf excess over the box
    d_in = np.minimum(x - lo, hi - x).min(-1)
    d_out = np.maximum(np.maximum(lo - x, x - hi), 0).max(-1)
    truth = np.where(inside, d_in, -d_out)
    np.testing.assert_allclose(box.signed_distance(torch.tensor(x)).numpy(), truth, atol=1e-12)


def test_box_unconstrained_coordinates_are_ignored():
    box = Box((None, 0.0), (None, 1.0))
    sd = box.signed_distance(t([1e6, 0.5], [-1e6, 0.5], [0.0, 2.0]))
    np.testing.assert_allclose(sd.numpy(), [0.5, 0.5, -1.0])
    everywhere = Box((None, None), (None, None))
    assert torch.isinf(everywhere.signed_distance(t([0.0, 0.0]))).all()


def test_box_one_sided_with_infinite_bound():
    """``inf`` is an allowed bound (parse_number reads it); a half-space must not give NaN."""
    box = Box(("1",), ("inf",))
    sd = box.signed_distance(t([0.0], [1.0], [3.5], [1e300]))
    assert torch.isfinite(sd).all()
    np.testing.assert_allclose(sd.numpy(), [-1.0, 0.0, 2.5, 1e300 - 1])
    below = Box(("-inf",), (2.0,))
    np.testing.assert_allclose(below.signed_distance(t([0.0], [3.0])).numpy(), [2.0, -1.0])


def test_box_dimension_mismatch_raises():
    with pytest.raises(ValueError, match="Box over 2 coordinates"):
        Box((0.0, 0.0), (1.0, 1.0)).signed_distance(torch.zeros(5, 3))


@pytest.mark.parametrize(
    "lo, hi, periodic, match",
    [
        ((0.0, 1.0), (1.0,), (), "differ in length"),
        ((0.0,), (None,), (), "give both lo and hi"),
        ((2.0,), (1.0,), (), "lo=2.0 > hi=1.0"),
        ((-PI,), (PI,), (0,), "periodic"),
        (("pi^2",), (4.0,), (), "cannot read"),
    ],
)
def test_box_rejects_bad_bounds(lo, hi, periodic, match):
    with pytest.raises(ValueError, match=match):
        Box(lo, hi, periodic)


# --- periodic arcs ----------------------------------------------------------------------------
def test_periodic_arc_around_pi_is_one_connected_arc():
    """|theta| >= pi - 0.25 written as [pi - 0.25, pi + 0.25] on a periodic coordinate."""
    arc = Box((PI - 0.25,), (PI + 0.25,), periodic=(0,))
    th = np.array(
        [
            PI,
            -PI,
            PI - 0.1,
            -PI + 0.1,
            3 * PI,
            -5 * PI + 0.05,
            PI - 0.25,
            -PI + 0.25,
            0.0,
            PI - 0.3,
            -PI + 0.3,
            2.0,
        ]
    )
    want = [
        0.25,
        0.25,
        0.15,
        0.15,
        0.25,
        0.2,
        0.0,
        0.0,
        -(PI - 0.25),
        -0.05,
        -0.05,
        -(PI - 2.0 - 0.25),
    ]
    got = arc.signed_distance(torch.tensor(th)[:, None]).numpy()
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_periodic_arc_matches_angular_distance_brute_force():
    rng = np.random.default_rng(1)
    for centre, half in [(PI, 0.25), (0.0, 1.0), (-PI + 0.1, 0.5), (PI / 8 * 3 / 2, PI / 16)]:
        arc = Box((centre - half,), (centre + half,), periodic=(0,))
        th = rng.uniform(-4 * PI, 4 * PI, 3000)
        truth = half - circle_distance(th, centre)
        got = arc.signed_distance(torch.tensor(th)[:, None]).numpy()
        np.testing.assert_allclose(got, truth, atol=1e-9)
        # membership agrees with |theta| >= pi - 0.25 style descriptions away from the edges
        member = circle_distance(th, centre) <= half
        assert (arc.contains(torch.tensor(th)[:, None]).numpy() == member)[
            np.abs(truth) > 1e-9
        ].all()


def test_same_interval_without_periodic_is_not_wrapped():
    flat = Box((PI - 0.25,), (PI + 0.25,))
    np.testing.assert_allclose(
        flat.signed_distance(t([-PI])).numpy(), [-(2 * PI - 0.25)], atol=1e-12
    )


def test_failure_arc_between_pi8_and_pi4():
    arc = Box((PI / 8,), (PI / 4,), periodic=(0,))
    th = torch.tensor([0.5, PI / 8 + 1e-9, 0.0, 1.0, -PI + 0.5, 0.5 + 2 * PI], dtype=torch.float64)[
        :, None
    ]
    assert arc.contains(th).tolist() == [True, True, False, False, False, True]


# --- combinations -----------------------------------------------------------------------------
def test_union_intersection_complement_against_boolean_logic():
    a = Box((0.0, 0.0), (2.0, 2.0))
    b = Box((1.0, -1.0), (3.0, 1.0))
    rng = np.random.default_rng(2)
    x = torch.tensor(rng.uniform(-1, 4, (3000, 2)))
    sa, sb = a.signed_distance(x), b.signed_distance(x)
    ia, ib = a.contains(x), b.contains(x)

    u, i, c = Union((a, b)), Intersection((a, b)), Complement(a)
    torch.testing.assert_close(u.signed_distance(x), torch.maximum(sa, sb))
    torch.testing.assert_close(i.signed_distance(x), torch.minimum(sa, sb))
    torch.testing.assert_close(c.signed_distance(x), -sa)
    away = (sa.abs() > 1e-9) & (sb.abs() > 1e-9)
    assert torch.equal(u.contains(x)[away], (ia | ib)[away])
    assert torch.equal(i.contains(x)[away], (ia & ib)[away])
    assert torch.equal(c.contains(x)[away], (~ia)[away])
    # the operators build the same things
    torch.testing.assert_close((a | b).signed_distance(x), u.signed_distance(x))
    torch.testing.assert_close((a & b).signed_distance(x), i.signed_distance(x))
    torch.testing.assert_close((~a).signed_distance(x), c.signed_distance(x))
    # hand values: (1.5, 0.5) lies in both: a gives 0.5, b gives 0.5
    np.testing.assert_allclose(u.signed_distance(t([1.5, 0.5])).numpy(), [0.5])
    np.testing.assert_allclose(i.signed_distance(t([2.5, 1.5])).numpy(), [-0.5])


def test_union_of_three_and_nested():
    parts = tuple(Box((float(k),), (k + 0.5,)) for k in range(3))
    u = Union(parts)
    np.testing.assert_allclose(
        u.signed_distance(t([0.25], [1.25], [2.75], [0.75])).numpy(), [0.25, 0.25, -0.25, -0.25]
    )
    nested = Intersection((u, Complement(Box((1.0,), (1.5,)))))
    assert nested.contains(t([0.25], [1.25], [2.25])).tolist() == [True, False, True]


# --- config -----------------------------------------------------------------------------------
def test_set_from_config_builds_paper_sets():
    failure = set_from_config(
        PAPER_FAILURE_CONFIG,
        periodic=(1,),
    )
    target = set_from_config(
        {
            "type": "box",
            "lo": [-1.1, "pi - 0.25", -0.1, -0.25],
            "hi": [-0.8, "pi + 0.25", 0.1, 0.25],
        },
        periodic=(1,),
    )
    x = t(
        [0.0, 0.0, 0.0, 0.0],  # safe
        [1.6, 0.0, 0.0, 0.0],  # off the track
        [0.0, 0.5, 0.0, 0.0],  # inside (pi/8, pi/4)
        [0.0, -0.5, 0.0, 0.0],  # mirrored angle is safe
        [-1.0, PI, 0.0, 0.0],  # at base
        [-1.0, -PI + 0.2, 0.05, -0.2],  # at base across the seam
        [-1.0, PI - 0.3, 0.0, 0.0],  # not hanging down enough
    )
    assert failure.contains(x).tolist() == [False, True, True, False, False, False, False]
    assert target.contains(x).tolist() == [False, False, False, False, True, True, False]
    # the box inherited the dynamics' periodic coordinate
    assert target.periodic == (1,)


def test_set_from_config_box_keeps_its_own_periodic_list():
    s = set_from_config(
        {"type": "box", "lo": [PI - 0.1], "hi": [PI + 0.1], "periodic": []}, periodic=(0,)
    )
    assert s.periodic == ()
    assert not s.contains(t([-PI])).item()


@pytest.mark.parametrize(
    "cfg, match",
    [
        ({"type": "box", "lo": [0], "hi": [1], "colour": "red"}, r"unknown key\(s\) \['colour'\]"),
        ({"type": "union", "sets": [], "extra": 1}, r"unknown key\(s\) \['extra'\]"),
        ({"type": "sphere", "centre": [0], "radius": 1}, "unknown set type 'sphere'"),
        ({"lo": [0], "hi": [1]}, "unknown set type None"),
        ({"type": "box", "lo": [0]}, "needs both 'lo' and 'hi'"),
        ({"type": "union", "sets": []}, "non-empty 'sets'"),
        ({"type": "intersection"}, "non-empty 'sets'"),
        (
            {"type": "complement", "set": {"type": "box", "lo": [0], "hi": [1], "bad": 0}},
            r"\['bad'\]",
        ),
        ({"type": "box", "lo": ["two"], "hi": [3]}, "cannot read 'two'"),
        ({"type": "box", "lo": [[0]], "hi": [1]}, "expected a number"),
    ],
)
def test_set_from_config_errors(cfg, match):
    with pytest.raises(ValueError, match=match):
        set_from_config(cfg)


def test_to_config_round_trip():
    s = Union(
        (
            Complement(Box((-1.5, None), (1.5, None))),
            Box((None, "pi/8"), (None, "pi/4"), periodic=(1,)),
        )
    )
    again = set_from_config(s.to_config())
    x = torch.tensor(np.random.default_rng(3).uniform(-3, 3, (500, 2)))
    torch.testing.assert_close(again.signed_distance(x), s.signed_distance(x))


# --- parse_number -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "text, value",
    [
        ("pi/8", math.pi / 8),
        ("pi / 4", math.pi / 4),
        ("-pi", -math.pi),
        ("pi - 0.25", math.pi - 0.25),
        ("2*pi/3", 2 * math.pi / 3),
        ("+1.5", 1.5),
        ("1e-3", 1e-3),
        ("inf", math.inf),
        ("-inf", -math.inf),
        (3, 3.0),
        (2.5, 2.5),
        (None, None),
    ],
)
def test_parse_number(text, value):
    assert parse_number(text) == value


@pytest.mark.parametrize(
    "text", ["pi**2", "__import__('os')", "x", "1 +", "", "pi(1)", "[1]", "'a'", "1 // 2"]
)
def test_parse_number_rejects_anything_but_arithmetic(text):
    with pytest.raises(ValueError):
        parse_number(text)


@pytest.mark.parametrize("value", [[1.0], {"a": 1}, object()])
def test_parse_number_rejects_non_numbers(value):
    with pytest.raises(ValueError, match="expected a number"):
        parse_number(value)


def test_box_scale_weights_each_face_distance_and_keeps_the_set():
    lo, hi = (-1.1, -0.1), (-0.8, 0.1)
    raw, scaled = Box(lo, hi), Box(lo, hi, scale=(1 / 0.15, 10.0))
    x = torch.tensor([[-0.95, 0.0], [-0.95, 0.09], [-0.82, 0.0], [-0.5, 0.3], [-0.95, -0.2]])
    # inside: the smallest of the weighted distances (0.15 * 6.67 = 1; 0.01 * 10 = 0.1; ...)
    expected = [min(0.15 / 0.15, 0.1 * 10), min(1.0, 0.01 * 10), min(0.02 / 0.15, 1.0)]
    # outside: minus the largest weighted violation
    expected += [-max(0.3 / 0.15, 0.2 * 10), -(0.1 * 10)]
    np.testing.assert_allclose(scaled(x).numpy(), expected, rtol=1e-6)
    assert torch.equal(scaled.contains(x), raw.contains(x))
    cfg = {"type": "box", "lo": list(lo), "hi": list(hi), "scale": ["1 / 0.15", 10]}
    built = set_from_config(cfg)
    np.testing.assert_allclose(built(x).numpy(), expected, rtol=1e-6)
    assert set_from_config(built.to_config()) == built
    for bad in ((1.0,), (1.0, 0.0), (1.0, -2.0), (1.0, math.inf)):
        with pytest.raises(ValueError, match="scale must be 2 finite positive"):
            Box(lo, hi, scale=bad)


def test_ball_is_a_euclidean_cylinder_in_its_coordinates():
    from deepra.envs.scalar_sets import compile_set
    from deepra.sets import Ball

    b = Ball((0, 2), (1.0, -1.0), 0.5)
    x = torch.tensor([[1.0, 7.0, -1.0], [1.3, -3.0, -0.6], [2.0, 0.0, -1.0]], dtype=torch.float64)
    # radius - |(x0, x2) - centre|: inside, on the surface, outside; x1 plays no part
    torch.testing.assert_close(b(x), torch.tensor([0.5, 0.0, -0.5], dtype=torch.float64))
    assert b.contains(x).tolist() == [True, True, False]
    assert set_from_config(b.to_config()) == b
    scalar = compile_set(~b)
    for z in x.tolist():
        assert scalar(z) == pytest.approx(-b(torch.tensor([z], dtype=torch.float64)).item())
    with pytest.raises(ValueError, match="radius"):
        Ball((0,), (0.0,), 0.0)
    with pytest.raises(ValueError, match="centre"):
        Ball((0, 1), (0.0,), 1.0)
    with pytest.raises(ValueError, match="periodic"):
        set_from_config({"type": "ball", "dims": [1], "centre": [0], "radius": 1}, periodic=(1,))
    with pytest.raises(ValueError, match="needs"):
        set_from_config({"type": "ball", "dims": [0], "radius": 1})
    with pytest.raises(ValueError, match="shape"):
        b(torch.zeros(3, 2))

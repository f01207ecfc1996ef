"""Waypoint paths: counts, geometry and spacing checked against formulas written out here."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import minimize_scalar

from softcli.errors import InputError
from softcli.experiments.paths import (circle, cylindrical_helix, heart, line, make_path, path_length,
                                       square, square_helix)


# ----------------------------------------------------------------------------- circle
def test_circle_points_lie_at_the_radius_around_the_centre():
    p = circle(0.03, 0.11, n=80, centre_xy=(0.01, -0.02))
    assert p.shape == (80, 3)
    r = np.hypot(p[:, 0] - 0.01, p[:, 1] + 0.02)
    np.testing.assert_allclose(r, 0.03, rtol=0, atol=1e-12)
    assert np.all(p[:, 2] == 0.11)


def test_circle_starts_at_start_deg_and_turns_from_x_toward_y():
    p = circle(0.02, 0.1, n=8, start_deg=90.0)
    np.testing.assert_allclose(p[0], [0.0, 0.02, 0.1], atol=1e-15)
    np.testing.assert_allclose(p[1], [-0.02 * math.sqrt(0.5), 0.02 * math.sqrt(0.5), 0.1], atol=1e-15)
    ang = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
    np.testing.assert_allclose(np.diff(ang), 2 * math.pi / 8, atol=1e-12)


def test_circle_is_sampled_uniformly_and_closes_without_repeating():
    p = circle(0.03, 0.11, n=80)
    chords = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
    np.testing.assert_allclose(chords, 2 * 0.03 * math.sin(math.pi / 80), rtol=1e-12)
    assert path_length(p) == pytest.approx(80 * 2 * 0.03 * math.sin(math.pi / 80), rel=1e-12)


def test_vertical_circle_lies_in_the_xz_plane_around_the_centre():
    p = circle(0.025, 0.1, n=40, centre_xy=(0.01, 0.0), plane="xz")
    assert np.all(p[:, 1] == 0.0)
    np.testing.assert_allclose(np.hypot(p[:, 0] - 0.01, p[:, 2] - 0.1), 0.025, atol=1e-12)
    np.testing.assert_allclose(p[10], [0.01, 0.0, 0.125], atol=1e-15)  # a quarter turn: +x -> +z


# ----------------------------------------------------------------------------- square
def _square_arc_position(p, a):
    """Arc length of points on the square of half side a (centre 0) from (a, -a), counter-clockwise."""
    x, y = p[:, 0], p[:, 1]
    s = np.where(np.isclose(x, a) & (y < a - 1e-15), y + a,
        np.where(np.isclose(y, a) & (x > -a + 1e-15), 2 * a + (a - x),
        np.where(np.isclose(x, -a) & (y > -a + 1e-15), 4 * a + (a - y), 6 * a + (x + a))))
    return s


def test_square_perimeter_is_240_mm_for_a_30_mm_half_side():
    p = square(0.03, 0.11)
    assert p.shape == (80, 3)
    assert path_length(p) == pytest.approx(0.240, rel=1e-12)
    assert np.max(np.abs(p[:, :2]), axis=1) == pytest.approx(np.full(80, 0.03), abs=1e-15)


@pytest.mark.parametrize("start,n", [("corner", 80), ("mid", 80), (10.0, 77), (200.0, 33)])
def test_square_points_are_spaced_equally_along_the_path(start, n):
    a = 0.025
    p = square(a, 0.1, n=n, start=start)
    s = np.unwrap(_square_arc_position(p, a), period=8 * a)
    np.testing.assert_allclose(np.diff(s), 8 * a / n, rtol=1e-6)
    np.testing.assert_allclose(np.max(np.abs(p[:, :2]), axis=1), a, atol=1e-15)


def test_square_start_positions():
    a = 0.025
    np.testing.assert_allclose(square(a, 0.1, start="corner")[0, :2], [a, -a], atol=1e-15)
    np.testing.assert_allclose(square(a, 0.1, start="mid")[0, :2], [a, 0.0], atol=1e-15)
    np.testing.assert_allclose(square(a, 0.1, start=180.0)[0, :2], [-a, 0.0], atol=1e-15)
    np.testing.assert_allclose(square(a, 0.1, start=135.0)[0, :2], [-a, a], atol=1e-15)
    np.testing.assert_allclose(square(a, 0.1, n=80, start="corner")[20, :2], [a, a], atol=1e-15)


# ----------------------------------------------------------------------------- heart
def _heart_reference(width, height):
    """The classic heart written out here, scaled to width x height and centred."""
    def y_u(t):
        return 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    top = -minimize_scalar(lambda t: -y_u(t), bounds=(0.5, 1.5), method="bounded",
                           options={"xatol": 1e-12}).fun
    sx, sy = width / 32, height / (top + 17)
    off = 0.5 * (top - 17)

    def xy(t):
        return np.array([-sx * 16 * np.sin(t) ** 3, sy * (y_u(t) - off)])

    def speed(t):
        return math.hypot(sx * 48 * math.sin(t) ** 2 * math.cos(t),
                          sy * (-13 * math.sin(t) + 10 * math.sin(2 * t) + 6 * math.sin(3 * t)
                                + 4 * math.sin(4 * t)))
    return xy, speed


def test_heart_has_exactly_the_given_width_and_height():
    w, h = 0.06, 0.055
    xy, _ = _heart_reference(w, h)
    t = np.linspace(0, 2 * math.pi, 400001)
    ref = xy(t)
    assert np.ptp(ref[0]) == pytest.approx(w, rel=1e-12)
    assert np.ptp(ref[1]) == pytest.approx(h, rel=1e-9)
    dense = heart(w, h, n=100000)
    assert np.ptp(dense[:, 0]) == pytest.approx(w, rel=1e-8)
    assert np.ptp(dense[:, 1]) == pytest.approx(h, rel=1e-8)
    assert dense[:, 1].min() == pytest.approx(-h / 2, rel=1e-12)  # the point is a waypoint (even n)
    p = heart(w, h)  # the 80 waypoints lie inside the box, within 0.05 mm of each side
    assert np.all(np.abs(p[:, 0]) <= w / 2 + 1e-15) and np.all(np.abs(p[:, 1]) <= h / 2 + 1e-15)
    assert np.ptp(p[:, 0]) > w - 5e-5 and np.ptp(p[:, 1]) > h - 5e-5


def test_heart_points_are_spaced_equally_by_arc_length():
    w, h, n = 0.06, 0.055, 80
    p = heart(w, h, z_m=0.11, n=n)
    assert p.shape == (n, 3) and np.all(p[:, 2] == 0.11)
    xy, speed = _heart_reference(w, h)
    # parameter of each waypoint on the reference curve, then the arc length between them
    grid = np.linspace(0, 2 * math.pi, 20001)
    g = xy(grid)
    ts = []
    for q in p[:, :2]:
        i = int(np.argmin(np.hypot(g[0] - q[0], g[1] - q[1])))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        r = minimize_scalar(lambda t: float(np.sum((xy(t) - q) ** 2)), bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-13})
        assert math.sqrt(r.fun) < 1e-9  # on the curve
        ts.append(r.x)
    ts.append(2 * math.pi)
    arcs = [quad(speed, a, b, epsabs=1e-14, limit=200)[0] for a, b in zip(ts, ts[1:])]
    total = quad(speed, 0, math.pi, limit=200)[0] * 2
    np.testing.assert_allclose(arcs, total / n, rtol=1e-6)
    assert total == pytest.approx(0.19306, abs=1e-5)  # the seed says "about 180 mm"
    assert path_length(p) == pytest.approx(total, rel=2e-3)


def test_heart_is_centred_and_symmetric():
    p = heart()
    np.testing.assert_allclose(p[1:, 0], -p[:0:-1, 0], atol=1e-12)  # waypoint k mirrors n - k
    np.testing.assert_allclose(p[1:, 1], p[:0:-1, 1], atol=1e-12)
    np.testing.assert_allclose(p[0, 0], 0.0, atol=1e-15)
    assert p[1, 0] < 0  # from the dip toward -x: the same turning sense as the circle


# ----------------------------------------------------------------------------- line
def test_line_back_and_forth_covers_the_segment_twice():
    p = line(0.035, 0.1, n=8)
    np.testing.assert_allclose(p[:, 0], [-0.035, -0.0175, 0, 0.0175, 0.035, 0.0175, 0, -0.0175], atol=1e-15)
    assert np.all(p[:, 1] == 0) and np.all(p[:, 2] == 0.1)
    assert path_length(p) == pytest.approx(0.14, rel=1e-12)
    assert len(line(0.035, 0.1)) == 80


def test_line_one_way_and_along_y():
    p = line(0.035, 0.1, n=5, axis="y", back_and_forth=False)
    np.testing.assert_allclose(p[:, 1], np.linspace(-0.035, 0.035, 5), atol=1e-15)
    assert np.all(p[:, 0] == 0)
    assert path_length(p, closed=False) == pytest.approx(0.07)


# ----------------------------------------------------------------------------- helices
def test_cylindrical_helix_rises_half_a_millimetre_per_turn():
    p = cylindrical_helix(0.025, 0.1, rise_per_turn_m=0.0005, turns=15, points_per_turn=80,
                          centre_xy=(0.01, 0.0), start_deg=30.0)
    assert p.shape == (1200, 3)
    np.testing.assert_allclose(np.hypot(p[:, 0] - 0.01, p[:, 1]), 0.025, atol=1e-12)
    np.testing.assert_allclose(p[80::80, 2] - p[:-80:80, 2], 0.0005, atol=1e-15)
    np.testing.assert_allclose(p[::80, :2], np.tile([0.01 + 0.025 * math.cos(math.radians(30)),
                                                     0.025 * math.sin(math.radians(30))], (15, 1)), atol=1e-12)
    assert p[0, 2] == 0.1 and p[-1, 2] == pytest.approx(0.1 + 0.0005 * 1199 / 80)


def test_square_helix_repeats_the_square_with_a_linear_rise():
    p = square_helix(0.025, 0.1, turns=15, points_per_turn=80)
    assert p.shape == (1200, 3)
    np.testing.assert_allclose(p[:80, :2], square(0.025, 0.1)[:, :2], atol=1e-15)
    np.testing.assert_allclose(p[80:160, :2], p[:80, :2], atol=1e-15)
    np.testing.assert_allclose(np.diff(p[:, 2]), 0.0005 / 80, atol=1e-15)


# ----------------------------------------------------------------------------- dispatch, errors
def test_make_path_dispatches_on_shape_with_keyword_arguments():
    np.testing.assert_array_equal(make_path({"shape": "circle", "radius_m": 0.03, "z_m": 0.11}), circle(0.03, 0.11))
    np.testing.assert_array_equal(make_path({"shape": "heart"}), heart())
    assert make_path({"shape": "square_helix", "half_side_m": 0.025, "z0_m": 0.1, "turns": 2}).shape == (160, 3)


@pytest.mark.parametrize("spec,message", [
    ({"shape": "hexagon"}, "path.shape = 'hexagon': allowed circle, square, heart, line, cylindrical_helix, square_helix"),
    ({"radius_m": 0.03}, "path.shape: missing; allowed circle"),
    ({"shape": "circle", "radius_m": -0.03, "z_m": 0.1}, "path.radius_m = -0.03: must be > 0"),
    ({"shape": "circle", "radius_m": 0.03}, "path.z_m: missing for circle"),
    ({"shape": "circle", "radius_m": 0.03, "z_m": 0.1, "radius": 1}, "path.radius = 1: not a parameter of circle"),
    ({"shape": "square", "half_side_m": 0.03, "z_m": 0.1, "n": 1}, "path.n = 1: must be an integer >= 2"),
    ({"shape": "square", "half_side_m": 0.03, "z_m": 0.1, "n": 2.5}, "path.n = 2.5: must be an integer >= 2"),
    ({"shape": "line", "half_length_m": 0.03, "z_m": float("inf")}, "path.z_m = inf: must be finite"),
    ({"shape": "line", "half_length_m": "3e-2", "z_m": 0.1}, "path.half_length_m = '3e-2': not a number"),
    ({"shape": "line", "half_length_m": 0.03, "z_m": 0.1, "axis": "z"}, "path.axis = 'z': allowed x, y"),
    ({"shape": "circle", "radius_m": 0.03, "z_m": 0.1, "plane": "yz"}, "path.plane = 'yz': allowed xy, xz"),
    ({"shape": "circle", "radius_m": 0.03, "z_m": 0.1, "centre_xy": [0.0]}, "path.centre_xy = [0.0]: give two numbers"),
    ({"shape": "circle", "radius_m": True, "z_m": 0.1}, "path.radius_m = True: not a number"),
    ({"shape": "cylindrical_helix", "radius_m": 0.03, "z0_m": 0.1, "turns": 0.01, "points_per_turn": 10},
     "path.turns = 0.01: turns x points_per_turn (0.1) must be a whole number >= 2"),
])
def test_bad_path_specs_raise_one_input_error_naming_the_key(spec, message):
    with pytest.raises(InputError) as e:
        make_path(spec)
    assert str(e.value).startswith(message)
    assert "\n" not in str(e.value) and e.value.exit_code == 2


def test_direct_calls_validate_too():
    with pytest.raises(InputError, match=r"^width_m = 0: must be > 0$"):
        heart(width_m=0)
    with pytest.raises(InputError, match=r"^start = 'edge': allowed corner, mid$"):
        square(0.03, 0.1, start="edge")

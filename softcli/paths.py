"""Waypoint paths of the seed's experiments (docs/protocols.md; thesis 4.2.2-4.4.3).

Every generator returns an (n, 3) float array of tip waypoints [m] in the robot base frame
(+z from the clamp toward the tip; the robot hangs, so +z points down). Closed paths are sampled
uniformly by arc length and do not repeat their first point at the end; they all run with the
polar angle increasing from +x toward +y: counter-clockwise seen from below the tip (looking back
at the clamp along -z), clockwise seen from the clamp.

This module sits below analysis and experiments (docs/architecture.md): both use the paths, and
`softcli.experiments.paths` re-exports it for the experiment kinds and older imports.

`make_path(spec)` is the one entry point for experiment files: it dispatches on `spec["shape"]`
and turns every bad key or value into one InputError line naming it.
"""
from __future__ import annotations

import functools
import inspect
import math
import numbers
from collections.abc import Mapping, Sequence

import numpy as np

from .errors import InputError

__all__ = ["circle", "square", "heart", "line", "cylindrical_helix", "square_helix", "path_length", "SHAPES",
           "make_path"]

_HEART_GRID = 2**15  # parameter intervals of the heart's arc-length table (2**10 is too coarse for 1e-6)


# ----------------------------------------------------------------------------- validation
def _number(name, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} = {value!r}: not a number")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{name} = {value!r}: must be finite")
    return v


def _positive(name, value) -> float:
    v = _number(name, value)
    if v <= 0:
        raise InputError(f"{name} = {value!r}: must be > 0")
    return v


def _count(name, value, minimum=2) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{name} = {value!r}: must be an integer >= {minimum}")
    if value < minimum:
        raise InputError(f"{name} = {value!r}: must be an integer >= {minimum}")
    return int(value)


def _centre(value, name="centre_xy") -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) != 2:
        raise InputError(f"{name} = {value!r}: give two numbers [m]")
    return _number(name, value[0]), _number(name, value[1])


def _choice(name, value, allowed):
    if not isinstance(value, str) or value not in allowed:
        raise InputError(f"{name} = {value!r}: allowed {', '.join(allowed)}")
    return value


# ----------------------------------------------------------------------------- circle
def circle(radius_m, z_m, n=80, centre_xy=(0.0, 0.0), start_deg=0.0, plane="xy") -> np.ndarray:
    """(n, 3) waypoints [m] uniformly spaced on a circle, the first at angle start_deg.

    plane="xy": horizontal circle at height z_m around (cx, cy); the angle increases from +x toward
    +y (counter-clockwise seen from below the tip, i.e. looking along -z).
    plane="xz": vertical circle in the plane y = cy around (cx, cy, z_m); the angle increases from
    +x toward +z.
    """
    r = _positive("radius_m", radius_m)
    z = _number("z_m", z_m)
    n = _count("n", n)
    cx, cy = _centre(centre_xy)
    a0 = math.radians(_number("start_deg", start_deg))
    plane = _choice("plane", plane, ("xy", "xz"))
    th = a0 + 2.0 * np.pi * np.arange(n) / n
    u, v = r * np.cos(th), r * np.sin(th)
    if plane == "xy":
        return np.column_stack([cx + u, cy + v, np.full(n, z)])
    return np.column_stack([cx + u, np.full(n, cy), z + v])


# ----------------------------------------------------------------------------- square
def _square_xy(s, a):
    """Points at arc length s (any real) along the square of half side a, centred on 0, starting
    at the corner (a, -a) and running counter-clockwise (+x side first, upward)."""
    s = np.mod(np.asarray(s, dtype=float), 8.0 * a)
    side = np.minimum((s // (2.0 * a)).astype(int), 3)
    u = s - 2.0 * a * side  # distance along the current side, 0..2a
    x = np.choose(side, [np.full_like(u, a), a - u, np.full_like(u, -a), -a + u])
    y = np.choose(side, [-a + u, np.full_like(u, a), a - u, np.full_like(u, -a)])
    return x, y


def _square_start(start, a) -> float:
    """Arc length (from the corner (a, -a)) of a square path's first point.

    "corner": the corner (+a, -a); "mid": the middle (+a, 0) of the +x side; a number: the point
    where the ray from the centre at that polar angle [deg] meets the square.
    """
    if isinstance(start, str):
        return {"corner": 0.0, "mid": a}[_choice("start", start, ("corner", "mid"))]
    phi = math.radians(_number("start", start))
    c, s = math.cos(phi), math.sin(phi)
    m = max(abs(c), abs(s))
    x, y = a * c / m, a * s / m
    if abs(c) >= abs(s):
        pos = y + a if c > 0 else 4 * a + (a - y)
    else:
        pos = 2 * a + (a - x) if s > 0 else 6 * a + (x + a)
    return pos % (8 * a)


def square(half_side_m, z_m, n=80, centre_xy=(0.0, 0.0), start="corner") -> np.ndarray:
    """(n, 3) waypoints [m] spaced uniformly by arc length along a closed square (perimeter
    8 * half_side_m) at height z_m, counter-clockwise seen from below (+x side traversed toward +y).

    start: "corner" begins at the corner (cx + a, cy - a); "mid" at the middle of the +x side
    (cx + a, cy); a number [deg] where the ray from the centre at that angle meets the square.
    """
    a = _positive("half_side_m", half_side_m)
    z = _number("z_m", z_m)
    n = _count("n", n)
    cx, cy = _centre(centre_xy)
    s = _square_start(start, a) + 8.0 * a * np.arange(n) / n
    x, y = _square_xy(s, a)
    return np.column_stack([cx + x, cy + y, np.full(n, z)])


# ----------------------------------------------------------------------------- heart
# The classic heart x = 16 sin^3 t, y = 13 cos t - 5 cos 2t - 2 cos 3t - cos 4t, run with x -> -x
# so that it turns the same way as the circle. t = 0 is the dip between the lobes, t = pi the point.
def _heart_unit(t):
    t = np.asarray(t, dtype=float)
    x = -16.0 * np.sin(t) ** 3
    y = 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    return x, y


def _heart_unit_velocity(t):
    """d(x, y)/dt of _heart_unit."""
    dx = -48.0 * np.sin(t) ** 2 * np.cos(t)
    dy = -13 * np.sin(t) + 10 * np.sin(2 * t) + 6 * np.sin(3 * t) + 4 * np.sin(4 * t)
    return dx, dy


@functools.lru_cache(maxsize=1)
def _heart_unit_ymax() -> float:
    """Top of the lobes of the unit heart: Newton on dy/dt = 0 near t = 0.908 (to rounding)."""
    t = 0.908
    for _ in range(50):
        d1 = -13 * math.sin(t) + 10 * math.sin(2 * t) + 6 * math.sin(3 * t) + 4 * math.sin(4 * t)
        d2 = -13 * math.cos(t) + 20 * math.cos(2 * t) + 18 * math.cos(3 * t) + 16 * math.cos(4 * t)
        step = d1 / d2
        t -= step
        if abs(step) < 1e-15:
            break
    return 13 * math.cos(t) - 5 * math.cos(2 * t) - 2 * math.cos(3 * t) - math.cos(4 * t)


@functools.lru_cache(maxsize=1)
def _heart_grid():
    """Parameter grid on [0, 2 pi] and the unit heart's velocity on it. Both cusps (t = 0, pi,
    where the speed vanishes with a kink) are nodes, so the trapezoid rule stays O(h^2)."""
    t = np.linspace(0.0, 2.0 * np.pi, _HEART_GRID + 1)
    return t, *_heart_unit_velocity(t)


def heart(width_m=0.06, height_m=0.055, z_m=0.11, n=80, centre_xy=(0.0, 0.0)) -> np.ndarray:
    """(n, 3) waypoints [m] spaced uniformly by arc length on a parametric heart at height z_m.

    The curve (the classic x = 16 sin^3 t, y = 13 cos t - 5 cos 2t - 2 cos 3t - cos 4t) is scaled
    separately in x and y so that its own bounding box is exactly width_m x height_m, centred on
    centre_xy, lobes toward +y. The waypoints lie on that curve, so their extent can be a fraction
    of a millimetre smaller where no waypoint falls on an extreme. The first waypoint is the dip
    between the lobes; with even n the point of the heart is waypoint n/2. Counter-clockwise seen
    from below like the circle. Defaults (60 x 55 mm) give a curve 193.1 mm long.
    """
    w = _positive("width_m", width_m)
    h = _positive("height_m", height_m)
    z = _number("z_m", z_m)
    n = _count("n", n)
    cx, cy = _centre(centre_xy)
    y_hi, y_lo = _heart_unit_ymax(), -17.0
    sx, sy = w / 32.0, h / (y_hi - y_lo)
    t, dx, dy = _heart_grid()
    v = np.hypot(sx * dx, sy * dy)  # speed of the scaled curve
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    tk = np.interp(s[-1] * np.arange(n) / n, s, t)
    x, y = _heart_unit(tk)
    return np.column_stack([cx + sx * x, cy + sy * (y - 0.5 * (y_hi + y_lo)), np.full(n, z)])


# ----------------------------------------------------------------------------- line
def line(half_length_m, z_m, n=80, axis="x", back_and_forth=True, centre_xy=(0.0, 0.0)) -> np.ndarray:
    """(n, 3) waypoints [m] on a straight segment through centre_xy along `axis` ("x" or "y"),
    from -half_length_m to +half_length_m.

    back_and_forth=True: out and back, n points in all spaced uniformly along the closed 4 * half
    path (the start again would be the next point); False: n points from one end to the other
    (an open path, both ends included).
    """
    h = _positive("half_length_m", half_length_m)
    z = _number("z_m", z_m)
    n = _count("n", n)
    axis = _choice("axis", axis, ("x", "y"))
    if not isinstance(back_and_forth, bool):
        raise InputError(f"back_and_forth = {back_and_forth!r}: give true or false")
    cx, cy = _centre(centre_xy)
    if back_and_forth:
        s = 4.0 * h * np.arange(n) / n
        u = np.where(s <= 2.0 * h, s - h, 3.0 * h - s)
    else:
        u = np.linspace(-h, h, n)
    zeros = np.zeros(n)
    x, y = (u, zeros) if axis == "x" else (zeros, u)
    return np.column_stack([cx + x, cy + y, np.full(n, z)])


# ----------------------------------------------------------------------------- helices
def _turn_count(turns, points_per_turn) -> int:
    tn = _positive("turns", turns)
    ppt = _count("points_per_turn", points_per_turn)
    total = tn * ppt
    if abs(total - round(total)) > 1e-9 * max(1.0, total) or round(total) < 2:
        raise InputError(f"turns = {turns!r}: turns x points_per_turn ({total:g}) must be a whole number >= 2")
    return int(round(total))


def cylindrical_helix(radius_m, z0_m, rise_per_turn_m=0.0005, turns=15, points_per_turn=80,
                      centre_xy=(0.0, 0.0), start_deg=0.0) -> np.ndarray:
    """(turns * points_per_turn, 3) waypoints [m] on a helix around a vertical axis through
    centre_xy: angle as in circle(), z = z0_m + rise_per_turn_m * (turns done so far).

    Waypoint k is at angle start_deg + 360 k / points_per_turn; the point that would close the
    last turn is not included.
    """
    r = _positive("radius_m", radius_m)
    z0 = _number("z0_m", z0_m)
    rise = _number("rise_per_turn_m", rise_per_turn_m)
    count = _turn_count(turns, points_per_turn)
    ppt = int(points_per_turn)
    cx, cy = _centre(centre_xy)
    a0 = math.radians(_number("start_deg", start_deg))
    k = np.arange(count)
    th = a0 + 2.0 * np.pi * k / ppt
    return np.column_stack([cx + r * np.cos(th), cy + r * np.sin(th), z0 + rise * k / ppt])


def square_helix(half_side_m, z0_m, rise_per_turn_m=0.0005, turns=15, points_per_turn=80,
                 centre_xy=(0.0, 0.0), start="corner") -> np.ndarray:
    """(turns * points_per_turn, 3) waypoints [m]: square() repeated `turns` times with z rising
    linearly in arc length, z = z0_m + rise_per_turn_m * (turns done so far); `start` as in square().
    """
    a = _positive("half_side_m", half_side_m)
    z0 = _number("z0_m", z0_m)
    rise = _number("rise_per_turn_m", rise_per_turn_m)
    count = _turn_count(turns, points_per_turn)
    ppt = int(points_per_turn)
    cx, cy = _centre(centre_xy)
    k = np.arange(count)
    x, y = _square_xy(_square_start(start, a) + 8.0 * a * k / ppt, a)
    return np.column_stack([cx + x, cy + y, z0 + rise * k / ppt])


# ----------------------------------------------------------------------------- length, dispatch
def path_length(points, closed=True) -> float:
    """Length [m] of the polyline through `points` (n, 3); closed=True adds the segment from the
    last point back to the first."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or len(p) < 2:
        return 0.0
    if closed:
        p = np.vstack([p, p[:1]])
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


SHAPES = {
    "circle": circle,
    "square": square,
    "heart": heart,
    "line": line,
    "cylindrical_helix": cylindrical_helix,
    "square_helix": square_helix,
}


def make_path(spec: Mapping) -> np.ndarray:
    """(n, 3) waypoints [m] of the path spec["shape"], the other keys being that generator's
    keyword arguments. Any bad shape, key or value raises InputError naming `path.<key>`."""
    if not isinstance(spec, Mapping):
        raise InputError(f"path = {spec!r}: give a mapping with a 'shape' key")
    allowed = ", ".join(SHAPES)
    if "shape" not in spec:
        raise InputError(f"path.shape: missing; allowed {allowed}")
    shape = spec["shape"]
    if not isinstance(shape, str) or shape not in SHAPES:
        raise InputError(f"path.shape = {shape!r}: allowed {allowed}")
    fn = SHAPES[shape]
    params = inspect.signature(fn).parameters
    kwargs = {k: v for k, v in spec.items() if k != "shape"}
    for key, value in kwargs.items():
        if key not in params:
            raise InputError(f"path.{key} = {value!r}: not a parameter of {shape}; "
                             f"allowed {', '.join(params)}")
    missing = [k for k, p in params.items() if p.default is inspect.Parameter.empty and k not in kwargs]
    if missing:
        raise InputError(f"path.{missing[0]}: missing for {shape} (required: {', '.join(missing)})")
    try:
        return fn(**kwargs)
    except InputError as e:
        raise InputError(f"path.{e}") from None

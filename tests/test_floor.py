"""Tests of the floor: interpolation, forces, map files and their errors, the default
map, and ``flatfloor floor show``."""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
import pytest
import yaml
from PIL import Image

from flatfloor import MapError, OutOfMapError, Platform
from flatfloor.cli import main as cli_main
from flatfloor.model.floor import GRAVITY, Floor, floor_wrench_at, height_gradient_at, local_maximum, local_minimum

REPO = Path(__file__).resolve().parents[1]
CIRCLE_CENTRE, CIRCLE_RADIUS = (0.5, 2.0), 0.5


# ---------------------------------------------------------------------- factories
@pytest.fixture(scope="module")
def platform() -> Platform:
    return Platform.default()


@pytest.fixture(scope="module")
def default_floor() -> Floor:
    return Floor.default()


def quadratic_floor(a=2e-4, b=-3e-4, c=1e-4, d=-5e-5, e=2e-5, n=33, cell=0.05) -> tuple[Floor, Callable, Callable]:
    """Floor sampled from ``h = a x + b y + c x^2 + d y^2 + e x y`` (reproduced exactly
    by the interpolation), with the exact height and gradient functions."""
    axis = (np.arange(n) - (n - 1) / 2) * cell
    xx, yy = np.meshgrid(axis, axis)

    def h(x, y):
        return a * x + b * y + c * x**2 + d * y**2 + e * x * y

    def grad(x, y):
        return np.stack([a + 2 * c * x + e * y, b + 2 * d * y + e * x], axis=-1)

    return Floor.from_array(h(xx, yy), cell, name="quadratic"), h, grad


def ramp_floor(sx: float, sy: float, n: int = 17, cell: float = 0.1) -> Floor:
    axis = (np.arange(n) - (n - 1) / 2) * cell
    xx, yy = np.meshgrid(axis, axis)
    return Floor.from_array(1e-3 + sx * xx + sy * yy, cell, name="ramp")


def write_map(tmp_path: Path, image: np.ndarray | Image.Image, meta: dict | None = None, name: str = "m") -> Path:
    png = tmp_path / f"{name}.png"
    img = image if isinstance(image, Image.Image) else Image.fromarray(image)
    img.save(png)
    if meta is not None:
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(meta))
    return png


GOOD_META = {"size": [1.6, 1.6], "height_range": [0.0, 0.001]}


def gray17(dtype=np.uint16) -> np.ndarray:
    full = np.iinfo(dtype).max
    return (np.linspace(0, 1, 17)[None, :].repeat(17, 0) * full).astype(dtype)


# ---------------------------------------------------------------------- interpolation
def test_quadratic_surface_is_reproduced_exactly():
    floor, h, grad = quadratic_floor()
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.8, 0.8, size=(200, 2))
    pts[:4] = [[-0.8, -0.8], [0.8, 0.8], [-0.8, 0.8], [0.0, 0.0]]  # corners (ghost nodes) and a node
    np.testing.assert_allclose(floor.height(pts), h(pts[:, 0], pts[:, 1]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(floor.gradient(pts), grad(pts[:, 0], pts[:, 1]), rtol=0, atol=1e-14)


def test_gradient_is_the_derivative_of_the_height(default_floor):
    rng = np.random.default_rng(2)
    pts = rng.uniform([-2.3, -4.4], [2.3, 4.4], size=(300, 2))
    step = 1e-6
    ex, ey = np.array([step, 0.0]), np.array([0.0, step])
    fd = np.stack(
        [
            (default_floor.height(pts + ex) - default_floor.height(pts - ex)) / (2 * step),
            (default_floor.height(pts + ey) - default_floor.height(pts - ey)) / (2 * step),
        ],
        axis=-1,
    )
    g = default_floor.gradient(pts)
    assert np.abs(g).max() > 1e-4  # the map has real slopes
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-9)


def test_height_and_gradient_are_continuous_across_cell_borders(default_floor):
    x, y = default_floor.node_coordinates()
    eps = 1e-9
    rng = np.random.default_rng(3)
    cols = rng.integers(150, 360, size=40)
    ys = rng.uniform(-4.0, 4.0, size=40)
    left = np.stack([x[cols] - eps, ys], axis=-1)
    right = np.stack([x[cols] + eps, ys], axis=-1)
    scale = np.abs(default_floor.gradient(left)).max()
    np.testing.assert_allclose(default_floor.height(left), default_floor.height(right), rtol=0, atol=1e-11)
    np.testing.assert_allclose(default_floor.gradient(left), default_floor.gradient(right), rtol=0, atol=1e-6 * scale)
    below = np.stack([ys / 2, y[cols] - eps], axis=-1)
    above = np.stack([ys / 2, y[cols] + eps], axis=-1)
    np.testing.assert_allclose(default_floor.gradient(below), default_floor.gradient(above), rtol=0, atol=1e-6 * scale)


def test_height_interpolates_the_nodes(default_floor):
    x, y = default_floor.node_coordinates()
    j, i = np.meshgrid(np.arange(100, 400, 37), np.arange(100, 400, 41), indexing="ij")
    pts = np.stack([x[i], y[j]], axis=-1)
    np.testing.assert_allclose(default_floor.height(pts), default_floor.heights[j, i], rtol=0, atol=1e-15)


def test_shapes_follow_the_points(default_floor):
    assert default_floor.height([0.1, 0.2]).shape == ()
    assert default_floor.height(np.zeros((4, 5, 2))).shape == (4, 5)
    assert default_floor.gradient(np.zeros((4, 5, 2))).shape == (4, 5, 2)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        default_floor.height(np.zeros((4, 3)))


# ---------------------------------------------------------------------- forces
def test_tilted_plane_gives_m_g_slope_and_no_torque(platform):
    sx, sy = 2.5e-4, -1.5e-4
    floor = ramp_floor(sx, sy)
    np.testing.assert_allclose(floor.gradient([[0.1, -0.2], [0.33, 0.41]]), [[sx, sy], [sx, sy]], rtol=1e-12)
    w = floor.wrench(np.array([0.1, -0.2, 0.7, 0, 0, 0, 0]), platform)
    weight = platform.mass * GRAVITY
    # the default bearings' centroid is the centre of mass: no torque on a plane
    np.testing.assert_allclose(w, [-weight * sx, -weight * sy, 0.0], rtol=1e-12, atol=1e-12)


def test_tilted_plane_torque_with_bearings_off_centre(platform):
    sx, sy = 2.5e-4, -1.5e-4
    floor = ramp_floor(sx, sy)
    bearings = np.array([[0.3, 0.1], [0.0, 0.2], [-0.1, -0.1]])
    mass, theta = 150.0, 0.7
    fx, fy, mz = floor_wrench_at(*floor.kernel_data(), bearings, mass, 0.05, -0.1, theta)
    f_total = -mass * GRAVITY * np.array([sx, sy])
    c, s = math.cos(theta), math.sin(theta)
    cx, cy = np.array([[c, -s], [s, c]]) @ bearings.mean(axis=0)
    # equal forces at every bearing: M = (R centroid) x F_total
    np.testing.assert_allclose([fx, fy, mz], [*f_total, cx * f_total[1] - cy * f_total[0]], rtol=1e-12)


def test_wrench_equals_sum_of_bearing_forces(default_floor, platform):
    rng = np.random.default_rng(4)
    states = np.zeros((50, 7))
    states[:, :3] = rng.uniform([-2.0, -4.0, -np.pi], [2.0, 4.0, np.pi], size=(50, 3))
    w = default_floor.wrench(states, platform)
    b = platform.bearing_positions
    load = platform.mass * GRAVITY / len(b)
    for state, wk in zip(states, w):
        x, y, th = state[:3]
        rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        arms = b @ rot.T
        forces = -load * default_floor.gradient(arms + [x, y])
        torque = np.sum(arms[:, 0] * forces[:, 1] - arms[:, 1] * forces[:, 0])
        np.testing.assert_allclose(wk, [*forces.sum(axis=0), torque], rtol=1e-10, atol=1e-12)
    assert w.shape == (50, 3)
    assert default_floor.wrench(states[0], platform).shape == (3,)
    np.testing.assert_array_equal(default_floor.wrench(states[0], platform), w[0])


@numba.njit  # no cache: a test module's name depends on how pytest imports it
def _wrench_in_compiled_loop(flat, heights, x0, y0, cell, bearings, mass, poses):
    out = np.empty((poses.shape[0], 3))
    for k in range(poses.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = floor_wrench_at(
            flat, heights, x0, y0, cell, bearings, mass, poses[k, 0], poses[k, 1], poses[k, 2]
        )
    return out


def test_kernel_functions_work_from_python_and_from_njit(default_floor, platform):
    poses = np.array([[0.5, 1.5, 0.0], [0.0, 2.2, 1.0], [1.7, 1.2, -2.0]])
    data = default_floor.kernel_data()
    flat_flag, heights, x0, y0, cell = data
    assert flat_flag is False and heights.dtype == np.float64 and heights.flags.c_contiguous
    assert heights.shape == (513, 513) and (x0, y0, cell) == (-5.12, -5.12, 0.02)
    from_njit = _wrench_in_compiled_loop(*data, platform.bearing_positions, platform.mass, poses)
    from_python = [floor_wrench_at(*data, platform.bearing_positions, platform.mass, *p) for p in poses]
    np.testing.assert_array_equal(from_njit, from_python)
    states = np.hstack([poses, np.zeros((3, 4))])
    np.testing.assert_array_equal(default_floor.wrench(states, platform), from_njit)
    h, gx, gy = height_gradient_at(heights, x0, y0, cell, 0.5, 1.5)
    assert h == default_floor.height([0.5, 1.5]) and (gx, gy) == tuple(default_floor.gradient([0.5, 1.5]))


def test_outside_the_map(default_floor, platform):
    with pytest.raises(OutOfMapError, match=r"point \(6, 0\) m is outside the map.*x in \[-5\.12, 5\.12\]"):
        default_floor.height([[0.0, 0.0], [6.0, 0.0]])
    with pytest.raises(OutOfMapError, match="outside the map"):
        default_floor.gradient([0.0, -5.2])
    # the centre is on the map but a bearing (0.25 m ahead at theta = 0) is not
    with pytest.raises(OutOfMapError, match=r"pose \(x=5 m.*air bearing is outside the map"):
        default_floor.wrench([5.0, 0, 0, 0, 0, 0, 0], platform)
    assert all(math.isnan(v) for v in height_gradient_at(*default_floor.kernel_data()[1:], 5.2, 0.0))
    fw = floor_wrench_at(*default_floor.kernel_data(), platform.bearing_positions, platform.mass, 5.0, 0.0, 0.0)
    assert all(math.isnan(v) for v in fw)
    # the map's own edge is inside
    assert np.isfinite(default_floor.height([[5.12, 5.12], [-5.12, -5.12]])).all()


# ---------------------------------------------------------------------- the flat floor
def test_flat_floor(platform):
    flat = Floor.flat()
    assert flat.is_flat and flat.name == "flat"
    assert flat.extent == (-math.inf, math.inf, -math.inf, math.inf)
    assert flat.floor_area == (-2.4, 2.4, -4.5, 4.5)
    assert flat.kernel_data()[0] is True
    far = np.array([[1e4, -3e3], [0.0, 0.0]])
    np.testing.assert_array_equal(flat.height(far), [0.0, 0.0])
    np.testing.assert_array_equal(flat.gradient(far), np.zeros((2, 2)))
    np.testing.assert_array_equal(flat.wrench(np.array([[1e4, 5.0, 1.0, 0, 0, 0, 0]] * 2), platform), np.zeros((2, 3)))
    assert floor_wrench_at(*flat.kernel_data(), platform.bearing_positions, platform.mass, 1e4, 1e4, 0.3) == (0, 0, 0)
    assert flat.relief() == 0.0


def test_floor_is_immutable(default_floor):
    with pytest.raises(AttributeError):
        default_floor.cell = 0.01
    with pytest.raises(ValueError):
        default_floor.heights[0, 0] = 1.0


# ---------------------------------------------------------------------- the default map
def test_default_map_format(default_floor):
    assert default_floor.name == "default" and not default_floor.is_flat
    assert default_floor.shape == (513, 513)
    assert default_floor.cell == pytest.approx(0.02)
    assert default_floor.extent == pytest.approx((-5.12, 5.12, -5.12, 5.12))
    assert default_floor.floor_area == (-2.4, 2.4, -4.5, 4.5)
    with Image.open(REPO / "src/flatfloor/data/floors/default_floor.png") as img:
        assert img.size == (513, 513) and img.mode.startswith("I;16")
    assert Floor.load("default") is default_floor  # loaded once, shared (it is immutable)


def test_default_map_relief_and_medium_height_outside(default_floor):
    relief = default_floor.relief()
    assert 0.5e-3 < relief < 1.0e-3
    x, y = default_floor.node_coordinates()
    on = np.ix_(np.abs(y) <= 4.5, np.abs(x) <= 2.4)
    lo, hi = default_floor.heights[on].min(), default_floor.heights[on].max()
    # off the floor (beyond the blend band) the map is flat at the middle height
    off = default_floor.height([[3.0, 0.0], [-4.0, 4.8], [0.0, -5.0], [5.0, 5.0]])
    np.testing.assert_allclose(off, (lo + hi) / 2, atol=1e-7)
    np.testing.assert_allclose(default_floor.gradient([[3.0, 0.0], [0.0, -5.0]]), 0.0, atol=1e-9)


@pytest.mark.parametrize(
    "finder, named, radius",
    [(local_maximum, (1.75, 1.5), 0.4), (local_minimum, (0.5, 1.5), 0.3), (local_minimum, (0.0, 2.0), 0.3)],
)
def test_default_map_has_the_papers_landmarks(default_floor, finder, named, radius):
    found = finder(default_floor, named, radius)
    assert found is not None, f"no {finder.__name__} inside {radius} m of {named}"
    assert math.hypot(found[0] - named[0], found[1] - named[1]) < 0.15
    # and it is a real extremum of the interpolated floor: zero slope there, up to grid resolution
    g_at = np.hypot(*default_floor.gradient(found[:2]))
    g_around = np.hypot(*default_floor.gradient(np.array(found[:2]) + [[0.15, 0], [-0.15, 0], [0, 0.15], [0, -0.15]]).T)
    assert g_at < 0.2 * g_around.min()


def test_slope_into_the_minimum_near_0_2_is_the_steep_one(default_floor):
    def steepest(centre):
        r = np.linspace(0.02, 0.4, 20)[:, None]
        phi = np.linspace(0, 2 * np.pi, 36, endpoint=False)[None, :]
        pts = np.stack([centre[0] + r * np.cos(phi), centre[1] + r * np.sin(phi)], axis=-1)
        return np.hypot(*np.moveaxis(default_floor.gradient(pts), -1, 0)).max()

    assert steepest((0.0, 2.0)) > 1.3 * steepest((0.5, 1.5))


def test_default_map_push_along_the_test_circle(default_floor, platform):
    phi = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    states = np.zeros((phi.size, 7))
    states[:, 0] = CIRCLE_CENTRE[0] + CIRCLE_RADIUS * np.cos(phi)
    states[:, 1] = CIRCLE_CENTRE[1] + CIRCLE_RADIUS * np.sin(phi)
    push = np.hypot(*default_floor.wrench(states, platform)[:, :2].T)
    rms = math.sqrt(np.mean(push**2))
    assert 0.3 < rms < 0.7  # FACTS.md: the paper fits ~0.2 N, a prototype used 0.66 N
    assert push.max() < 3.0
    assert default_floor.metadata["generator"]["push_rms_N"] == pytest.approx(rms, abs=0.01)


def test_shipped_map_is_what_the_generator_makes(tmp_path, default_floor):
    spec = importlib.util.spec_from_file_location("make_default_floor", REPO / "scripts" / "make_default_floor.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    heights = module.build_heights(module.SEED)
    # the shipped file is the generator's grid, quantised to 16 bits over [0, 0.8 mm]
    np.testing.assert_allclose(default_floor.heights, heights, rtol=0, atol=0.8e-3 / 65535)
    np.testing.assert_array_equal(module.build_heights(module.SEED), heights)
    assert not np.array_equal(module.build_heights(module.SEED + 1), heights)


def test_paperlike_map_is_the_default_shape_at_the_papers_push(tmp_path, default_floor, platform):
    """The paper-like map: the generator's default map scaled to 0.29 mm relief, so its
    push along the test circle falls to the ~0.2 N rms the paper's pair of results fits."""
    spec = importlib.util.spec_from_file_location("make_default_floor", REPO / "scripts" / "make_default_floor.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    paper = Floor.load("paperlike")
    assert paper.name == "paperlike" and paper.floor_area == default_floor.floor_area
    relief = module.VARIANTS["paperlike"]
    np.testing.assert_allclose(paper.heights, module.build_heights(module.SEED, relief), rtol=0, atol=relief / 65535)
    # same shape: heights on the floor are the default's scaled by the relief ratio
    on = np.isfinite(paper.heights)
    np.testing.assert_allclose(paper.heights[on], default_floor.heights[on] * relief / module.RELIEF,
                               rtol=0, atol=2 * 0.8e-3 / 65535)
    figures = module.measure(paper, platform)
    assert 0.18 <= figures["push_rms_N"] <= 0.22
    assert figures["relief_mm"] == pytest.approx(0.29, abs=1e-3)
    assert all(pos is not None for pos in figures["landmarks"].values())
    assert module.measure(default_floor, platform)["push_rms_N"] > 2.5 * figures["push_rms_N"]


# ---------------------------------------------------------------------- map files
def test_save_and_load_round_trip(tmp_path):
    floor, _, _ = quadratic_floor(n=17, cell=0.1)
    for bits, levels in [(16, 65535), (8, 255)]:
        png, yml = floor.save(tmp_path / f"q{bits}.png", bits=bits, metadata={"description": "test"})
        back = Floor.from_file(png)
        assert yml == tmp_path / f"q{bits}.yaml" and back.name == str(png)
        span = floor.heights.max() - floor.heights.min()
        np.testing.assert_allclose(back.heights, floor.heights, rtol=0, atol=0.51 * span / levels)
        assert (back.x0, back.y0, back.cell) == pytest.approx((floor.x0, floor.y0, floor.cell))
        assert back.metadata == {"description": "test"}
    assert Floor.load(str(tmp_path / "q16.png")).name == str(tmp_path / "q16.png")
    assert Floor.load(str(tmp_path / "q16.yaml")).shape == (17, 17)


def test_load_with_explicit_yaml_origin_and_area(tmp_path):
    img = gray17()
    png = write_map(tmp_path, img, None)
    meta = dict(GOOD_META, origin=[1.0, 2.0], floor_area=[1.2, 2.4, 2.2, 3.0], image="m.png")
    other = tmp_path / "elsewhere.yaml"
    other.write_text(yaml.safe_dump(meta))
    floor = Floor.from_file(png, other)
    assert floor.extent == pytest.approx((1.0, 2.6, 2.0, 3.6))
    assert floor.floor_area == (1.2, 2.4, 2.2, 3.0)
    # black at column 0 (x = 1.0) to white at the last column (x = 2.6): 1 mm over 1.6 m
    np.testing.assert_allclose(floor.gradient([1.8, 2.8]), [0.001 / 1.6, 0.0], rtol=1e-4, atol=1e-12)  # 16-bit levels
    assert floor.height([1.0, 3.0]) == pytest.approx(0.0, abs=1e-15)


def test_image_row_0_is_the_top(tmp_path):
    img = np.zeros((17, 17), dtype=np.uint8)
    img[0, :] = 255  # top row white: high at the largest y
    floor = Floor.from_file(write_map(tmp_path, img, GOOD_META))
    assert floor.height([0.0, 0.8]) == pytest.approx(0.001)
    assert floor.height([0.0, -0.8]) == pytest.approx(0.0)


@pytest.mark.parametrize(
    "image, match",
    [
        (np.zeros((17, 33), np.uint8), r"m\.png: is 33 x 17 px; a map must be square"),
        (np.zeros((16, 16), np.uint8), r"is 16 x 16 px; the side must be 2\^N\+1"),
        (np.zeros((2, 2), np.uint8), r"the side must be 2\^N\+1 px with N >= 1"),
        (np.dstack([np.zeros((17, 17), np.uint8)] * 2 + [np.full((17, 17), 9, np.uint8)]), r"colour image \(mode RGB\)"),
        (np.zeros((17, 17, 4), np.uint8) + np.array([5, 5, 5, 128], np.uint8), r"colour image \(mode RGBA\)"),
    ],
)
def test_bad_images_are_refused(tmp_path, image, match):
    png = write_map(tmp_path, image, GOOD_META)
    with pytest.raises(MapError, match=match):
        Floor.from_file(png)


def test_palette_images(tmp_path):
    gray = Image.fromarray(gray17(np.uint8)).convert("P")  # a palette of grays is fine
    floor = Floor.from_file(write_map(tmp_path, gray, GOOD_META, name="gray"))
    assert floor.height([0.8, 0.0]) == pytest.approx(0.001)
    colours = Image.new("P", (17, 17))
    colours.putpalette([0, 0, 0, 255, 0, 0] + [0] * 762)
    colours.putpixel((3, 3), 1)
    with pytest.raises(MapError, match=r"colour image \(mode P\).*grayscale PNG"):
        Floor.from_file(write_map(tmp_path, colours, GOOD_META, name="colour"))


def test_unreadable_or_not_png(tmp_path):
    fake = tmp_path / "fake.png"
    fake.write_text("not an image")
    (tmp_path / "fake.yaml").write_text(yaml.safe_dump(GOOD_META))
    with pytest.raises(MapError, match=r"fake\.png: not a PNG image"):
        Floor.from_file(fake)
    jpeg = tmp_path / "photo.png"
    Image.fromarray(np.zeros((17, 17), np.uint8)).save(jpeg, format="JPEG")
    (tmp_path / "photo.yaml").write_text(yaml.safe_dump(GOOD_META))
    with pytest.raises(MapError, match=r"is a JPEG image, not a PNG"):
        Floor.from_file(jpeg)
    with pytest.raises(MapError, match=r"missing\.png: cannot be read"):
        Floor.from_file(tmp_path / "missing.png", tmp_path / "fake.yaml")


def test_missing_yaml(tmp_path):
    png = write_map(tmp_path, np.zeros((17, 17), np.uint8), None)
    with pytest.raises(MapError, match=r"m\.png: no YAML beside it \(looked for m\.yaml\).*size.*height_range"):
        Floor.from_file(png)
    with pytest.raises(MapError, match=r"nope\.yaml: cannot be read"):
        Floor.from_file(png, tmp_path / "nope.yaml")


@pytest.mark.parametrize(
    "meta, match",
    [
        ({"height_range": [0, 0.001]}, r"m\.yaml: 'size' is missing"),
        ({"size": [1.6, 1.6]}, r"'height_range' is missing"),
        ({"size": [0, 0], "height_range": [0, 0.001]}, r"'size' must be positive"),
        ({"size": [-1.6, 1.6], "height_range": [0, 0.001]}, r"'size' must be positive"),
        ({"size": [1.6, 0.8], "height_range": [0, 0.001]}, r"'size' must be equal in x and y"),
        ({"size": 1.6, "height_range": [0, 0.001]}, r"'size' must be a list of two finite numbers"),
        ({"size": [1.6, 1.6], "height_range": [0.001, 0.001]}, r"'height_range' must be .* h_white > h_black"),
        ({"size": [1.6, 1.6], "height_range": [0.002, 0.001]}, r"'height_range' must be .* h_white > h_black"),
        ({"size": [1.6, 1.6], "height_range": ["a", 1]}, r"'height_range' must be a list of two finite numbers"),
        (dict(GOOD_META, floor_area=[-1, 1, -0.5, 0.5]), r"'floor_area' .* is not inside the map extent"),
        (dict(GOOD_META, floor_area=[0.5, -0.5, -0.5, 0.5]), r"'floor_area' must have x_min < x_max"),
        (dict(GOOD_META, origin=[0.0]), r"'origin' must be a list of two finite numbers"),
        (dict(GOOD_META, resolution=0.1), r"unknown key\(s\) \['resolution'\]; allowed"),
        (dict(GOOD_META, image="other.png"), r"'image' is 'other\.png' but the map was loaded with m\.png"),
        ([1, 2], r"expected a mapping"),
    ],
)
def test_bad_yaml_is_refused(tmp_path, meta, match):
    png = write_map(tmp_path, np.zeros((17, 17), np.uint8), meta)
    with pytest.raises(MapError, match=match):
        Floor.from_file(png)


def test_load_spec_errors(tmp_path):
    assert Floor.load("flat").is_flat
    with pytest.raises(MapError, match=r"'nowhere\.png': not 'flat', a shipped map \['default', 'paperlike'\] or an existing map file"):
        Floor.load("nowhere.png")
    with pytest.raises(MapError, match=r"cannot be read"):
        Floor.load(str(tmp_path / "nowhere.yaml"))


# ---------------------------------------------------------------------- CLI
def test_cli_floor_show_writes_a_png(tmp_path, capsys):
    out = tmp_path / "floor.png"
    assert cli_main(["floor", "show", "-o", str(out), "--circle", "--dpi", "40"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert capsys.readouterr().out.strip() == str(out)
    with Image.open(out) as img:
        assert min(img.size) > 100


def test_cli_floor_show_a_map_file_and_a_bad_one(tmp_path, capsys):
    floor, _, _ = quadratic_floor(n=17, cell=0.1)
    png, _ = floor.save(tmp_path / "q.png")
    out = tmp_path / "q_fig.png"
    assert cli_main(["floor", "show", str(png), "-o", str(out), "--full", "--dpi", "40"]) == 0
    assert out.is_file()
    bad = write_map(tmp_path, np.zeros((16, 16), np.uint8), GOOD_META, name="bad")
    assert cli_main(["floor", "show", str(bad), "-o", str(tmp_path / "x.png")]) == 2
    assert "side must be 2^N+1" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_cli_floor_info(capsys):
    assert cli_main(["floor", "info"]) == 0
    text = capsys.readouterr().out
    assert "513 x 513 nodes" in text and "relief on the floor area: 0.800 mm" in text

"""jaxpark.render: pictures (PNG), animations (GIF), learning curves and the CLI's errors.

The pictures are checked by their pixels, not only their file headers: every figure the module
saves is captured (``Figure.savefig`` is wrapped), so a world point ``(x, y)`` of an axes maps to
the pixel it must land on through ``ax.transData``; the colours are the module's own constants.

Kept small for a loaded 2-core machine: one sampled perpendicular case file with two lots, one
short rollout of a constant policy (cheap sensors), hand-made trajectories, a handful of GIF frames.
"""

import dataclasses
import json
import math

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from PIL import Image

import casekit
import jaxpark
from jaxpark import render
from jaxpark.trajectory import Trajectory

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
DT = 0.1
FOOT_OFF = 0.5 * 3.57 - 0.55          # rear axle -> footprint centre of the default car (DESIGN §1)


# ---------------------------------------------------------------------------------------------
# Pixel helpers.

def rgb(colour):
    return np.array(to_rgb(colour)) * 255.0


def _rgb255(colour):
    """A matplotlib colour, or an RGB array already in 0..255."""
    return np.asarray(colour, float) if isinstance(colour, np.ndarray) else rgb(colour)


def over(top, alpha, bottom):
    """``top`` painted with ``alpha`` over ``bottom`` (colours or RGB arrays), as Agg blends."""
    return alpha * rgb(top) + (1 - alpha) * _rgb255(bottom)


def read_rgb(path, frame=0):
    with Image.open(path) as im:
        im.seek(frame)
        return np.asarray(im.convert("RGB"), np.float64)


def near(img, colour, tol):
    """Pixels within ``tol`` (per channel, 0..255) of ``colour``."""
    return np.max(np.abs(img - _rgb255(colour)), axis=-1) <= tol


class Mapping:
    """World (data) coordinates of a saved figure's axes -> pixel (row, col) of its image."""

    def __init__(self, fig, shape):
        self.fig, (self.h, self.w) = fig, shape[:2]

    def px(self, ax, x, y):
        pts = np.stack(np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float)), -1).reshape(-1, 2)
        frac = self.fig.transFigure.inverted().transform(ax.transData.transform(pts))
        rows = np.round((1 - frac[:, 1]) * self.h - 0.5).astype(int)
        cols = np.round(frac[:, 0] * self.w - 0.5).astype(int)
        return rows, cols

    def scale(self, ax):
        """Pixels per world unit along x (equal aspect: along y too)."""
        _, c = self.px(ax, [0.0, 1.0], [0.0, 0.0])
        return float(c[1] - c[0])

    def region(self, ax):
        """Slices of the image inside ``ax``'s area."""
        x0, y0, x1, y1 = ax.get_position().extents
        return (slice(int(math.ceil((1 - y1) * self.h)), int((1 - y0) * self.h)),
                slice(int(math.ceil(x0 * self.w)), int(x1 * self.w)))


def found_at(img, rows, cols, colour, tol, r=1):
    """Per point: whether a pixel of ``colour`` lies within ``r`` pixels of it."""
    mask = near(img, colour, tol)
    out = np.zeros(len(rows), bool)
    for i, (a, b) in enumerate(zip(rows, cols)):
        out[i] = mask[max(a - r, 0):a + r + 1, max(b - r, 0):b + r + 1].any()
    return out


@pytest.fixture
def saved(monkeypatch):
    """The figures saved while the test runs (render closes them; their transforms stay valid)."""
    figures = []
    original = Figure.savefig

    def savefig(self, *args, **kwargs):
        if not figures or figures[-1] is not self:
            figures.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return figures


def _traj(x, y, yaw, v, method="hand"):
    n = len(x)
    return Trajectory(t=np.arange(n) * DT, x=np.asarray(x, float), y=np.asarray(y, float),
                      yaw=np.asarray(yaw, float), v=np.asarray(v, float), steer=np.zeros(n), method=method)


def _straight(x0, y0, xs, v):
    """Along +x at y0 (yaw 0) through the rear-axle positions ``xs`` (forward or reverse)."""
    n = len(xs)
    return _traj(xs, np.full(n, y0), np.zeros(n), v)


def _forward_then_reverse():
    """From BASE_CASE's start (4, 8, 0): forward 6 m at 1 m/s to x = 10, then 2 m in reverse."""
    xs = np.r_[4.0 + 0.1 * np.arange(61), 10.0 - 0.1 * np.arange(1, 21)]
    v = np.r_[np.ones(60), 0.0, -np.ones(20)]
    return _straight(4.0, 8.0, xs, v)


def _draw(tmp_path, case, trajectory=None, name="one.png", dpi=100, inches=5.0, **kw):
    fig, ax = plt.subplots(figsize=(inches, inches), dpi=dpi)
    render.draw_case(ax, case, trajectory, **kw)
    out = tmp_path / name
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    img = read_rgb(out)
    return img, Mapping(fig, img.shape), ax


# ---------------------------------------------------------------------------------------------
# Fixtures.

@pytest.fixture(scope="module")
def lot(tmp_path_factory):
    """``(case_file, cases, trajectory of cases[0])``."""
    d = tmp_path_factory.mktemp("render")
    path = d / "cases.json"
    jaxpark.save_cases(path, jaxpark.sample_cases("perpendicular", 2, seed=3))
    cases = jaxpark.load_cases(path)
    params = jaxpark.make_params(jaxpark.EnvConfig(n_rays=8, grid_size=2, lidar_noise=0.0, max_steps=25))
    traj = jaxpark.rollout(params, lambda obs: jnp.array([0.5, -0.4]) + 0.0 * obs[:2], cases[0], method="constant")
    assert len(traj) > 5
    return path, cases, traj


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """BASE_CASE without its pedestrian: one static box at (7.5, 2.5), the spot at (10, 2.5)."""
    return casekit.load_one(tmp_path_factory.mktemp("base"), casekit.case_dict(name="base", moving=[]))


def _assert_png(path):
    assert path.read_bytes()[:8] == PNG_MAGIC, f"{path} is not a PNG"


def _real(boxes, mask):
    return np.asarray(boxes, float)[np.asarray(mask, bool)]


def _shrunk_points(box, f=0.6):
    """A box's centre and its corners pulled a fraction ``f`` of the way in from the centre."""
    c = render._corners(box)
    centre = np.asarray(box[:2], float)
    return np.vstack([centre, centre + f * (c - centre)])


def _edge_points(box, n_per_edge=25):
    c = render._corners(box)
    s = np.linspace(0.08, 0.92, n_per_edge)[:, None]
    return np.vstack([c[i] + s * (c[(i + 1) % 4] - c[i]) for i in range(4)])


# ---------------------------------------------------------------------------------------------
# draw_case.

def test_draw_case_pixels(tmp_path, base):
    img, m, ax = _draw(tmp_path, base, _forward_then_reverse(), title=False)
    s = m.scale(ax)
    assert 15 < s < 30                                            # ~21 px per metre here

    # The lot: floor inside, wall around it, each at its place.
    r, c = m.px(ax, [15.0, 2.0, 18.0], [15.0, 12.0, 18.0])
    assert np.all(near(img[r, c], render.C_FLOOR, 2))
    r, c = m.px(ax, [-0.18, 20.18, 10.0, 10.0], [10.0, 10.0, -0.18, 20.18])
    assert np.all(near(img[r, c], render.C_WALL, 2))

    # The obstacle: filled with its colour at its place (centre and inner points).
    obstacle = _real(base.obstacles, base.obstacle_mask)[0]
    pts = _shrunk_points(obstacle)
    r, c = m.px(ax, pts[:, 0], pts[:, 1])
    assert np.all(near(img[r, c], render.C_OBST, 3)), img[r, c]

    # The spot: a dashed outline of its colour along its edges, faintly filled inside.
    spot = np.asarray(base.spot, float)
    pts = _edge_points(spot)
    r, c = m.px(ax, pts[:, 0], pts[:, 1])
    dashed = found_at(img, r, c, render.C_SPOT, 12).mean()
    assert 0.4 < dashed < 0.9, dashed                             # dashes (4 on, 2.5 off), not a solid line
    inside = spot[:2] + np.array([[0.6, 1.2], [-0.6, -1.2], [0.6, -1.2], [-0.6, 1.2]])
    r, c = m.px(ax, inside[:, 0], inside[:, 1])
    assert np.all(near(img[r, c], over(render.C_SPOT, 0.10, render.C_FLOOR), 2)), img[r, c]
    # its heading arrow (+y here) in the spot colour on the spot's axis
    r, c = m.px(ax, [10.0, 10.0], [2.0, 3.0])
    assert np.all(found_at(img, r, c, render.C_SPOT, 30))

    # The start pose: a solid outline of the start colour (nothing else covers its edges here).
    foot0 = render._footprints(base, 4.0, 8.0, 0.0)[0]
    pts = _edge_points(foot0)
    pts = pts[np.abs(pts[:, 1] - 8.0) > 0.3]                      # not where the path crosses it
    r, c = m.px(ax, pts[:, 0], pts[:, 1])
    assert found_at(img, r, c, render.C_START, 12).mean() > 0.95

    # The path along y = 8: forward (blue) from 4 to 8 m, reverse (vermilion, drawn over it) 8..10 m.
    r, c = m.px(ax, np.linspace(4.3, 7.7, 18), 8.0)
    assert np.all(near(img[r, c], render.C_FORWARD, 3)), img[r, c]
    r, c = m.px(ax, np.linspace(8.3, 9.7, 8), 8.0)
    assert np.all(near(img[r, c], render.C_REVERSE, 3)), img[r, c]
    # The end pose (x = 8, reverse): its footprint outlined in the reverse colour and tinted
    # with it behind the line.
    end = render._footprints(base, 8.0, 8.0, 0.0)[0]
    pts = _edge_points(end)
    pts = pts[np.abs(pts[:, 1] - 8.0) > 0.3]
    r, c = m.px(ax, pts[:, 0], pts[:, 1])
    assert found_at(img, r, c, render.C_REVERSE, 12).mean() > 0.95
    r, c = m.px(ax, end[0] - 1.0, [8.5, 7.5])
    assert np.all(near(img[r, c], over(render.C_REVERSE, 0.28, render.C_FLOOR), 3)), img[r, c]
    # ... and the gear colours are nowhere else: every such pixel lies on the path's line (the
    # end pose's arrow runs along it too, up to 8 + FOOT_OFF + 1.6 m) or the end pose's outline.
    (er0, er1), (ec0, ec1) = m.px(ax, [end[0] - end[3] / 2, end[0] + end[3] / 2], [8.0 + end[4] / 2, 8.0 - end[4] / 2])
    outline = np.zeros(img.shape[:2], bool)
    outline[er0 - 2:er1 + 3, ec0 - 2:ec1 + 3] = True
    outline[er0 + 3:er1 - 2, ec0 + 3:ec1 - 2] = False
    for colour, (lo, hi), allowed in ((render.C_FORWARD, (3.8, 8.1), None),
                                      (render.C_REVERSE, (7.9, 8.0 + FOOT_OFF + 1.7), outline)):
        pure = near(img, colour, 3)
        if allowed is not None:
            pure &= ~allowed
        rows, cols = np.nonzero(pure)
        assert rows.size > (hi - lo - 0.5) * s                     # a line along the whole stretch
        (r0, r1), (c0, c1) = m.px(ax, [lo, hi], [8.0 + 0.25, 8.0 - 0.25])
        assert rows.min() >= r0 and rows.max() <= r1 and cols.min() >= c0 and cols.max() <= c1, colour


def test_empty_lot_has_no_obstacle_pixels(tmp_path, base):
    """The obstacle colour covers the obstacle's area in pixels; an empty lot has none of it."""
    img, m, ax = _draw(tmp_path, base, title=False)
    box = _real(base.obstacles, base.obstacle_mask)[0]
    area = box[3] * box[4] * m.scale(ax) ** 2
    count = near(img, render.C_OBST, 3).sum()
    assert 0.8 * area < count < 1.02 * area, (count, area)       # less the 1 px edge ring

    empty = base.replace(obstacle_mask=np.zeros_like(np.asarray(base.obstacle_mask)))
    img, m, ax = _draw(tmp_path, empty, title=False, name="empty.png")
    assert near(img, render.C_OBST, 3).sum() == 0
    assert near(img, render.C_OBST_EDGE, 5)[m.region(ax)].sum() == 0
    r, c = m.px(ax, box[0], box[1])
    assert near(img[r, c], render.C_FLOOR, 2).all()               # bare floor where the box was
    # the spot and the start are still drawn
    r, c = m.px(ax, *_edge_points(np.asarray(base.spot, float)).T)
    assert found_at(img, r, c, render.C_SPOT, 12).mean() > 0.4


def test_moving_obstacle_box_and_path(tmp_path):
    """A pedestrian at (12, 12) walking +x at 0.8 m/s: a filled box at its t = 0 place and a
    dotted path of its centre to the right wall (x = 20, after 10 s) and back."""
    case = casekit.load_one(tmp_path, casekit.case_dict(name="ped", obstacles=[], moving=[
        {"x": 12.0, "y": 12.0, "yaw": 0.0, "length": 0.8, "width": 0.8, "vx": 0.8, "vy": 0.0}]))
    img, m, ax = _draw(tmp_path, case, title=False, dpi=150)
    r, c = m.px(ax, *_shrunk_points(np.array([12.0, 12.0, 0.0, 0.8, 0.8])).T)
    assert np.all(near(img[r, c], render.C_MOVING, 3)), img[r, c]
    r, c = m.px(ax, np.linspace(13.0, 19.5, 60), 12.0)
    dotted = found_at(img, r, c, render.C_MOVING, 40).mean()
    assert 0.2 < dotted < 0.95, dotted                            # dots, not a solid line
    rows, cols = np.nonzero(near(img, render.C_MOVING, 40))
    (r0, r1), (c0, c1) = m.px(ax, [11.3, 20.2], [12.6, 11.4])
    assert rows.min() >= r0 and rows.max() <= r1 and cols.min() >= c0 and cols.max() <= c1
    # it turned back at the wall: nothing of it beyond x = 20, and at 19.8 m the path is there
    r, c = m.px(ax, np.linspace(19.5, 19.95, 6), 12.0)
    assert found_at(img, r, c, render.C_MOVING, 40, r=2).any()


def test_moving_track_is_the_simulator_s(tmp_path):
    """The drawn pedestrians are where the simulator puts them: ``moving_track`` equals the env's
    own moving boxes step by step (``jaxpark.env.advance``), reflections off the walls included,
    and only the real (masked) rows are returned."""
    import jax

    from jaxpark.env import advance

    case = casekit.load_one(tmp_path, casekit.case_dict(name="bouncy", obstacles=[], moving=[
        {"x": 0.4, "y": 10.0, "yaw": 0.2, "length": 0.5, "width": 0.5, "vx": -1.2, "vy": 0.0},
        {"x": 19.7, "y": 19.8, "yaw": 0.0, "length": 0.4, "width": 0.4, "vx": 1.0, "vy": 1.1},
        {"x": 15.0, "y": 0.3, "yaw": 1.0, "length": 0.6, "width": 0.4, "vx": 0.0, "vy": -0.9}]))
    assert case.capacity[1] > 3                                       # empty moving slots too
    params = jaxpark.make_params(jaxpark.EnvConfig(n_rays=8, grid_size=1, lidar_noise=0.0))
    n = 40

    @jax.jit
    def simulate(case):
        def one(state, _):
            state = advance(params, state, jnp.zeros(2))
            return state, state.moving
        start = jaxpark.reset_to(params, case, jax.random.key(0))
        return jnp.concatenate([start.moving[None], jax.lax.scan(one, start, None, length=n)[1]])

    want = np.asarray(simulate(case.strip()))[:, :3]
    got = render.moving_track(case, n + 1, 0.1)
    assert got.shape == (n + 1, 3, 7)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)   # float32; XLA may fuse x + v dt (an ulp)
    # each bounced off its wall(s): the velocity components toward them flipped, the others kept
    np.testing.assert_allclose(got[-1, :, 5:7], [[1.2, 0.0], [-1.0, -1.1], [0.0, 0.9]], atol=1e-6)
    assert np.all((got[:, :, :2] >= 0.0) & (got[:, :, :2] <= 20.0))


def test_collision_is_marked(tmp_path, base):
    """Driving into the static box: a red footprint where the first collision happens and the
    title in the failure colour (``check_trajectory``'s verdict)."""
    # Straight down (yaw -pi/2) from above the box at x = 7.5: the nose runs into its top.
    start = {"x": 7.5, "y": 9.0, "yaw": -math.pi / 2}
    case = base.replace(start=np.asarray([start["x"], start["y"], start["yaw"]], np.float32))
    n = 41
    y = 9.0 - 0.1 * np.arange(n)
    tr = _traj(np.full(n, 7.5), y, np.full(n, -math.pi / 2), np.ones(n))
    check = jaxpark.check_trajectory(case, tr)
    assert not check.collision_free
    fig, ax = plt.subplots(figsize=(5, 5), dpi=100)
    render.draw_case(ax, case, tr, check=check)
    fig.savefig(tmp_path / "hit.png", dpi=100)
    plt.close(fig)
    img = read_rgb(tmp_path / "hit.png")
    m = Mapping(fig, img.shape)
    # The nose (front bumper, wheelbase + front overhang ahead of the rear axle) reaches the box's
    # top (y = 2.5 + 1.8 = 4.3) when the rear axle is at y = 4.3 + 3.02.
    hit_y = 2.5 + 1.8 + 3.02
    foot = render._footprints(case, 7.5, hit_y, -math.pi / 2)[0]
    pts = _edge_points(foot)
    pts = pts[np.abs(pts[:, 0] - 7.5) > 0.3]                      # the long sides, off the path line
    r, c = m.px(ax, pts[:, 0], pts[:, 1])
    assert found_at(img, r, c, render.C_FAIL, 12).mean() > 0.8
    assert ax.get_title().splitlines()[1].startswith("strict ✗") and "collision" in ax.get_title()
    assert to_rgb(ax.title.get_color()) == to_rgb(render.C_FAIL)


# ---------------------------------------------------------------------------------------------
# render_cases and the CLI.

def _panels(fig):
    return [ax for ax in fig.axes if ax.axison]


def test_render_cases_png(lot, tmp_path, saved):
    _, cases, traj = lot
    out = tmp_path / "grid.png"
    assert render.render_cases(cases, [traj, None], out) == str(out)
    _assert_png(out)
    img = read_rgb(out)
    assert img.shape[1] > img.shape[0] > 200                      # two panels side by side
    (fig,) = saved
    m = Mapping(fig, img.shape)
    panels = _panels(fig)
    assert len(panels) == 2
    assert panels[0].get_position().x1 < panels[1].get_position().x0   # case 0 on the left
    for case, ax in zip(cases, panels):
        # every static obstacle of the lot is filled at its place, in its own panel
        obstacles = _real(case.obstacles, case.obstacle_mask)
        assert len(obstacles) >= 2
        r, c = m.px(ax, obstacles[:, 0], obstacles[:, 1])
        assert np.all(near(img[r, c], render.C_OBST, 3)), (case.name, img[r, c])
        r, c = m.px(ax, *_edge_points(np.asarray(case.spot, float)).T)
        assert found_at(img, r, c, render.C_SPOT, 12).mean() > 0.4, case.name
        # the obstacle colour inside the lot covers about the obstacles' area
        area = (obstacles[:, 3] * obstacles[:, 4]).sum() * m.scale(ax) ** 2
        count = near(img[m.region(ax)], render.C_OBST, 3).sum()
        assert 0.7 * area < count < 1.05 * area, (case.name, count, area)
    # The constant policy reverses (throttle -0.4) all the way: the path is vermilion, in the
    # left panel only; the right panel (no trajectory) has no gear colour at all.
    assert np.all(traj.v[1:] < 0)
    r, c = m.px(panels[0], traj.x[2:-1], traj.y[2:-1])
    assert found_at(img, r, c, render.C_REVERSE, 6).mean() > 0.9
    for colour in (render.C_FORWARD, render.C_REVERSE):
        assert near(img[m.region(panels[1])], colour, 6).sum() == 0
    assert near(img[m.region(panels[0])], render.C_FORWARD, 6).sum() == 0
    # titles: judged by check_trajectory on the left, the lot's name and scenario on the right
    check = jaxpark.check_trajectory(cases[0], traj)
    assert to_rgb(panels[0].title.get_color()) == to_rgb(render.C_OK if check.strict else render.C_FAIL)
    assert panels[0].get_title().startswith(f"{cases[0].name} · constant")
    assert panels[1].get_title() == f"{cases[1].name} (perpendicular)"


def test_render_cases_rejects_mismatched_lists(lot, tmp_path):
    _, cases, traj = lot
    with pytest.raises(ValueError, match="2 cases but 1 trajectories"):
        render.render_cases(cases, [traj], tmp_path / "x.png")
    with pytest.raises(ValueError, match="at least one case"):
        render.render_cases([], None, tmp_path / "x.png")


def test_cli_png_with_trajectory_csv(lot, tmp_path, capsys, saved):
    path, cases, traj = lot
    csv = tmp_path / "traj.csv"
    traj.save_csv(csv)
    out = tmp_path / "one.png"
    assert render.main(["--cases", str(path), "--case", cases[0].name, "--trajectory", str(csv), "--out", str(out)]) == 0
    _assert_png(out)
    img = read_rgb(out)
    (fig,) = saved
    (ax,) = _panels(fig)
    m = Mapping(fig, img.shape)
    r, c = m.px(ax, traj.x[2:-1], traj.y[2:-1])                   # the CSV's path, drawn where it goes
    assert found_at(img, r, c, render.C_REVERSE, 6).mean() > 0.9
    check = jaxpark.check_trajectory(cases[0], traj)
    line = next(l for l in capsys.readouterr().out.splitlines() if cases[0].name in l)
    assert f"strict={int(check.strict)} loose={int(check.loose)} collision={int(not check.collision_free)}" in line


def _render_png(args, out, saved):
    """``python -m jaxpark.render ARGS --out OUT`` (a PNG): ``(pixels, the saved figure, its
    Mapping)``."""
    assert render.main(args + ["--out", str(out)]) == 0
    _assert_png(out)
    img = read_rgb(out)
    (fig,) = saved
    return img, fig, Mapping(fig, img.shape)


def test_cli_lots_only(lot, tmp_path, saved):
    path, cases, _ = lot
    img, fig, m = _render_png(["--cases", str(path)], tmp_path / "lots.png", saved)
    panels = _panels(fig)
    assert [ax.get_title() for ax in panels] == [f"{c.name} (perpendicular)" for c in cases]
    for case, ax in zip(cases, panels):
        obstacles = _real(case.obstacles, case.obstacle_mask)
        r, c = m.px(ax, obstacles[:, 0], obstacles[:, 1])
        assert np.all(near(img[r, c], render.C_OBST, 3))
    # no trajectory: no gear colour anywhere (not even in the legend)
    assert near(img, render.C_FORWARD, 6).sum() == 0 and near(img, render.C_REVERSE, 6).sum() == 0


def test_unknown_case_lists_available(lot, tmp_path, capsys):
    path, cases, _ = lot
    rc = render.main(["--cases", str(path), "--case", "nope-999", "--out", str(tmp_path / "x.png")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "nope-999" in err and cases[0].name in err and cases[1].name in err
    assert not (tmp_path / "x.png").exists()


def test_bad_arguments(lot, tmp_path):
    path, _, _ = lot
    with pytest.raises(SystemExit) as e:
        render.main(["--cases", str(path), "--out", str(tmp_path / "x.bmp")])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        render.main(["--cases", str(path), "--method", "sac", "--out", str(tmp_path / "x.png")])  # needs --policy
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        render.main(["--help"])
    assert e.value.code == 0
    assert not (tmp_path / "x.png").exists()


def _stand_in_policy(path):
    """A small deterministic function of a noisy observation (no trained policy has to load)."""
    config = jaxpark.EnvConfig(n_rays=8, grid_size=2, lidar_noise=0.2, max_steps=25)
    act = lambda obs: jnp.stack([jnp.tanh(5.0 * (obs[10] - obs[16])), jnp.tanh(1.0 + 3.0 * (obs[9] - obs[13]))])
    return casekit.StandInPolicy(path, config, act)


@pytest.fixture
def policy_dir(tmp_path, monkeypatch):
    """A policy directory whose policy is :func:`_stand_in_policy` (a stand-in ``jaxpark.policies``
    module in ``sys.modules``, where the planner interface finds it)."""
    directory = tmp_path / "policy"
    directory.mkdir()
    casekit.install_stand_in_policies(monkeypatch, _stand_in_policy)
    return directory


@pytest.fixture
def planner_calls(monkeypatch):
    """Spies on ``jaxpark.planners.dispatch.make_planner``: ``(calls, yielded)``, the arguments of
    every call and the trajectories its planners yielded. Render must plan through it."""
    from jaxpark.planners import dispatch

    calls, yielded, real = [], [], dispatch.make_planner

    def spy(method, **kwargs):
        calls.append((method, kwargs))
        planner = real(method, **kwargs)
        run = planner.run

        def recorded(p, cases):
            for traj in run(p, cases):
                yielded.append(traj)
                yield traj

        planner.run = recorded
        return planner

    monkeypatch.setattr(dispatch, "make_planner", spy)
    return calls, yielded


def test_cli_learned_method_plans_through_make_planner(lot, tmp_path, policy_dir, planner_calls, saved, capsys,
                                                       monkeypatch):
    """``--method sac --policy DIR``: one ``make_planner`` call with evaluate's and plan's default
    seed (12345), and the trajectories it yields are the ones drawn, where they go."""
    path, cases, _ = lot
    calls, yielded = planner_calls
    drawn, real_render_cases = [], render.render_cases
    monkeypatch.setattr(render, "render_cases", lambda cs, ts, out, **kw: drawn.extend(ts) or real_render_cases(cs, ts, out, **kw))
    out = tmp_path / "sac.png"
    assert render.main(["--cases", str(path), "--method", "sac", "--policy", str(policy_dir), "--out", str(out)]) == 0
    assert calls == [("sac", {"policy": str(policy_dir), "seed": 12345})]
    assert len(yielded) == 2 and all(d is y for d, y in zip(drawn, yielded))
    _assert_png(out)
    img = read_rgb(out)
    (fig,) = saved
    m = Mapping(fig, img.shape)
    printed = capsys.readouterr().out
    for case, ax, traj in zip(cases, _panels(fig), yielded):
        assert traj.method == "sac" and len(traj) > 5
        assert ax.get_title().startswith(f"{case.name} · sac")
        r, c = m.px(ax, traj.x[2:-1], traj.y[2:-1])
        gear = found_at(img, r, c, render.C_FORWARD, 6) | found_at(img, r, c, render.C_REVERSE, 6)
        assert gear.mean() > 0.9
        check = jaxpark.check_trajectory(case, traj)
        line = next(l for l in printed.splitlines() if l.strip().startswith(case.name))
        assert f"strict={int(check.strict)} loose={int(check.loose)} collision={int(not check.collision_free)}" in line


def test_cli_passes_seed_and_hybrid_config_to_the_planner(lot, tmp_path, monkeypatch):
    """``--seed`` reaches the learned planner, ``--hybrid-config`` the Hybrid A* one (a stand-in
    planner here: the wiring, not the planning, is under test)."""
    from jaxpark.planners import dispatch

    path, cases, traj = lot
    calls = []

    def fake(method, **kwargs):
        calls.append((method, kwargs))
        return dispatch.Planner(method=method, config={}, run=lambda p, cs: iter([traj] * len(cs)))

    monkeypatch.setattr(dispatch, "make_planner", fake)
    args = ["--cases", str(path), "--case", cases[0].name, "--out", str(tmp_path / "x.png")]
    assert render.main(args + ["--method", "ddqn", "--policy", str(tmp_path), "--seed", "7"]) == 0
    yaml = tmp_path / "ha.yaml"
    yaml.write_text("margin: 0.1\n")
    assert render.main(args + ["--method", "hybrid_astar", "--hybrid-config", str(yaml)]) == 0
    assert render.main(args + ["--method", "hybrid_astar"]) == 0
    assert render.main(args + ["--method", "sac", "--policy", str(tmp_path), "--fallback", "hybrid_astar",
                               "--hybrid-config", str(yaml)]) == 0
    assert calls == [("ddqn", {"policy": str(tmp_path), "seed": 7}), ("hybrid_astar", {"config": str(yaml)}),
                     ("hybrid_astar", {"config": None}),
                     ("sac", {"policy": str(tmp_path), "seed": 12345, "fallback": "hybrid_astar", "config": str(yaml)})]


def test_cli_planning_errors_are_one_line(lot, tmp_path, capsys, monkeypatch):
    """A bad method, policy or config: exit status 2 and one line that names the problem; nothing
    is drawn."""
    path, _, _ = lot
    out = tmp_path / "x.png"
    args = ["--cases", str(path), "--out", str(out)]

    def usage_error(extra, words):
        with pytest.raises(SystemExit) as e:
            render.main(args + extra)
        err = capsys.readouterr().err
        assert e.value.code == 2 and all(w in err for w in words), err

    usage_error(["--method", "ppo"], ["--method", "invalid choice: 'ppo'"])
    usage_error(["--method", "sac"], ["--method sac needs --policy DIR"])
    usage_error(["--policy", str(tmp_path)], ["--policy needs --method"])
    usage_error(["--method", "hybrid_astar", "--policy", str(tmp_path)], ["--policy is only for the learned methods"])
    usage_error(["--method", "sac", "--policy", str(tmp_path), "--hybrid-config", "ha.yaml"],
                ["--hybrid-config needs --method hybrid_astar or --fallback hybrid_astar"])
    usage_error(["--method", "hybrid_astar", "--fallback", "hybrid_astar"], ["--fallback needs a learned --method"])

    def error(extra, message):
        assert render.main(args + extra) == 2
        err = capsys.readouterr().err
        assert err.strip() == f"error: {message}" and err.count("\n") == 1, err

    # a stand-in whose every policy fails to load
    casekit.install_stand_in_policies(monkeypatch, lambda d: (_ for _ in ()).throw(ValueError("policy.json: not a policy")))
    missing = tmp_path / "no-such-policy"
    error(["--method", "sac", "--policy", str(missing)], f"no policy directory {str(missing)!r}")
    error(["--method", "dqn", "--policy", str(tmp_path)], f"cannot load the policy in {tmp_path}: policy.json: not a policy")
    error(["--method", "hybrid_astar", "--hybrid-config", str(tmp_path / "nope.yaml")],
          f"{tmp_path / 'nope.yaml'}: no such config file")
    bad = tmp_path / "bad.yaml"
    bad.write_text("no_such_key: 1\n")
    assert render.main(args + ["--method", "hybrid_astar", "--hybrid-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "no_such_key" in err and err.count("\n") == 1, err
    assert not out.exists()


def test_cli_trajectory_directory(lot, tmp_path, saved):
    """``--trajectory DIR`` reads ``python -m jaxpark.plan``'s output: DIR/NAME.csv + summary.json."""
    path, cases, traj = lot
    plans = tmp_path / "plans"
    plans.mkdir()
    traj.save_csv(plans / f"{cases[0].name}.csv")  # no file for cases[1]: drawn as a bare lot
    (plans / "summary.json").write_text(json.dumps({"method": "constant", "compile_s": 0.0, "cases": {
        cases[0].name: {"strict": False, "loose": False, "collision": True, "time_s": 0.01, "length_m": 1.0, "gear_shifts": 0}}}))
    out = tmp_path / "plans.png"
    with pytest.warns(UserWarning, match=cases[1].name):
        assert render.main(["--cases", str(path), "--trajectory", str(plans), "--out", str(out)]) == 0
    _assert_png(out)
    img = read_rgb(out)
    (fig,) = saved
    m = Mapping(fig, img.shape)
    left, right = _panels(fig)
    # the summary's method and plan time reach the title of the case that has a file
    assert left.get_title().startswith(f"{cases[0].name} · constant") and "plan 10 ms" in left.get_title()
    assert right.get_title() == f"{cases[1].name} (perpendicular)"
    r, c = m.px(left, traj.x[2:-1], traj.y[2:-1])
    assert found_at(img, r, c, render.C_REVERSE, 6).mean() > 0.9
    assert near(img[m.region(right)], render.C_REVERSE, 6).sum() == 0


# ---------------------------------------------------------------------------------------------
# animate.

def _car_centroids(path, n_frames, colour, under):
    """Per GIF frame: the centroid (row, col) of the pixels of the car's colour (``colour`` at
    alpha 0.55 over one of the ``under`` colours)."""
    out = []
    for k in range(n_frames):
        img = read_rgb(path, k)
        mask = np.zeros(img.shape[:2], bool)
        for u in under:
            mask |= near(img, over(colour, 0.55, u), 10)
        rows, cols = np.nonzero(mask)
        assert rows.size > 50, (k, rows.size)
        out.append((rows.mean(), cols.mean(), rows.size))
    return np.asarray(out)


@pytest.mark.parametrize("gear", ["forward", "reverse"])
def test_animate_gif_car_moves(tmp_path, base, saved, gear):
    """41 samples at 2 m/s along y = 8, at most 8 frames: every 6th sample and the last; the car's
    footprint, in its gear's colour, is where the trajectory puts it in each frame."""
    n = 41
    if gear == "forward":
        xs, v, colour = 4.0 + 0.2 * np.arange(n), np.full(n, 2.0), render.C_FORWARD
        case = base
    else:
        xs, v, colour = 14.0 - 0.2 * np.arange(n), np.full(n, -2.0), render.C_REVERSE
        case = base.replace(start=np.asarray([14.0, 8.0, 0.0], np.float32))
    tr = _straight(xs[0], 8.0, xs, v)
    assert jaxpark.check_trajectory(case, tr).drivable
    out = tmp_path / "episode.gif"
    assert render.animate(case, tr, out, max_frames=8, dpi=60) == str(out)
    frames = [0, 6, 12, 18, 24, 30, 36, 40]
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == len(frames)
        assert im.info["duration"] == pytest.approx(1000 * 6 * DT, abs=1)   # about real time
        size = im.size
    fig = saved[0]
    (ax,) = fig.axes
    m = Mapping(fig, (size[1], size[0]))
    start_fill = over(render.C_START, 0.18, render.C_FLOOR)
    cen = _car_centroids(out, len(frames), colour, [render.C_FLOOR, start_fill])
    # The car's centroid is the footprint's centre at each frame's sample ...
    r, c = m.px(ax, xs[frames] + FOOT_OFF, 8.0)
    np.testing.assert_allclose(cen[:, 1], c, atol=1.5)
    np.testing.assert_allclose(cen[:, 0], r, atol=1.5)
    # ... so it moves in the direction of travel, 1.2 m (6 samples) between frames.
    step = np.diff(cen[:, 1])
    s = m.scale(ax)
    sign = 1 if gear == "forward" else -1
    np.testing.assert_allclose(sign * step[:-1], 1.2 * s, atol=2.0)
    assert sign * step[-1] == pytest.approx(0.8 * s, abs=2.0)     # the last frame: 4 samples on
    # the car's pixels cover about its footprint (3.57 m x 1.63 m, less the path line across it)
    assert np.all(cen[:, 2] < 3.57 * 1.63 * s * s) and np.all(cen[:, 2] > 0.6 * 3.57 * 1.63 * s * s)
    # the other gear's colour is never the car's
    other = render.C_REVERSE if gear == "forward" else render.C_FORWARD
    assert near(read_rgb(out, 3), over(other, 0.55, render.C_FLOOR), 10).sum() == 0


def test_animate_lot_rollout(lot, tmp_path, saved):
    """The sampled rollout (reverse with the wheel turned): frames and the car follow it."""
    _, cases, traj = lot
    out = tmp_path / "episode.gif"
    render.animate(cases[0], traj, out, max_frames=8, dpi=60)
    n = len(traj)
    stride = math.ceil(n / 8)
    frames = list(range(0, n, stride)) + ([n - 1] if (n - 1) % stride else [])
    with Image.open(out) as im:
        assert im.n_frames == len(frames) <= 8
        size = im.size
    fig = saved[0]
    (ax,) = fig.axes
    m = Mapping(fig, (size[1], size[0]))
    feet = render._footprints(cases[0], traj.x[frames], traj.y[frames], traj.yaw[frames])
    r, c = m.px(ax, feet[:, 0], feet[:, 1])
    # the car's pixels (reverse colour over the floor or the start's tint) centre on its footprint
    cen = _car_centroids(out, len(frames), render.C_REVERSE,
                         [render.C_FLOOR, over(render.C_START, 0.18, render.C_FLOOR), over(render.C_SPOT, 0.10, render.C_FLOOR)])
    np.testing.assert_allclose(cen[:, 1], c, atol=3.0)
    np.testing.assert_allclose(cen[:, 0], r, atol=3.0)


def test_animate_without_trajectory_moves_the_pedestrians(tmp_path, saved):
    """No trajectory: only the moving boxes move, ``vx`` metres a second, for ``duration_s``."""
    case = casekit.load_one(tmp_path, casekit.case_dict(name="ped", moving=[
        {"x": 12.0, "y": 12.0, "yaw": 0.0, "length": 0.8, "width": 0.8, "vx": 0.8, "vy": 0.0}]))
    out = tmp_path / "peds.gif"
    render.animate(case, None, out, duration_s=2.0, max_frames=5, dpi=60)
    with Image.open(out) as im:
        assert im.n_frames == 5                                   # samples 0, 5, 10, 15, 20
        size = im.size
    fig = saved[0]
    (ax,) = fig.axes
    m = Mapping(fig, (size[1], size[0]))
    imgs = [read_rgb(out, k) for k in range(5)]
    masks = [near(img, render.C_MOVING, 12) for img in imgs]
    static = np.logical_and.reduce(masks)                         # the dotted path, in every frame
    cols = np.array([np.nonzero(mk & ~static)[1].mean() for mk in masks])
    _, want = m.px(ax, 12.0 + 0.8 * 0.5 * np.arange(5), 12.0)
    np.testing.assert_allclose(cols, want, atol=1.5)
    # and no car is drawn
    for img in imgs:
        assert near(img, over(render.C_FORWARD, 0.55, render.C_FLOOR), 10).sum() == 0


# ---------------------------------------------------------------------------------------------
# Polygon obstacles, lots of other sizes, TPCAP cases.

# A U (non-convex: its notch, x 20..24 and y 4..10, is open at the top) and a triangle, in a
# 30 m x 12 m lot.
U_SHAPE = [[18.0, 2.0], [26.0, 2.0], [26.0, 10.0], [24.0, 10.0], [24.0, 4.0], [20.0, 4.0], [20.0, 10.0], [18.0, 10.0]]
TRIANGLE = [[12.0, 9.0], [16.0, 9.0], [14.0, 11.5]]
U_INSIDE = [(19.0, 6.0), (25.0, 6.0), (22.0, 3.0), (19.0, 9.5), (25.0, 2.5)]     # in its arms and base
U_NOTCH = [(22.0, 7.0), (21.0, 5.0), (23.0, 9.5), (22.0, 4.6)]                   # in the notch
TRIANGLE_INSIDE = [(14.0, 10.0), (13.0, 9.3), (15.0, 9.3), (14.0, 10.6)]


def _shoelace(points):
    x, y = np.asarray(points, float).T
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@pytest.fixture(scope="module")
def poly_lot(tmp_path_factory):
    """BASE_CASE in a 30 m x 12 m lot with the U and the triangle (a ``jaxpark-cases/2`` file)."""
    d = tmp_path_factory.mktemp("poly")
    case = casekit.case_dict(name="poly", lot={"width": 30.0, "height": 12.0}, moving=[],
                             polygons=[{"vertices": U_SHAPE}, {"vertices": TRIANGLE}])
    path = casekit.write(d / "poly.json", [case], fmt="jaxpark-cases/2")
    (case,) = jaxpark.load_cases(path)
    assert int(np.asarray(case.polygon_mask).sum()) == 2
    return path, case


def _poly_checks(img, m, ax, fill, floor, tol=3):
    """The U's arms and the triangle filled with ``fill``, the U's notch bare ``floor``."""
    for pts in (U_INSIDE, TRIANGLE_INSIDE):
        r, c = m.px(ax, *np.asarray(pts).T)
        assert np.all(near(img[r, c], fill, tol)), img[r, c]
    r, c = m.px(ax, *np.asarray(U_NOTCH).T)
    assert np.all(near(img[r, c], floor, tol)), img[r, c]


def test_polygon_obstacles_filled_notch_bare(tmp_path, poly_lot):
    """Polygons are filled like the static boxes, with their edge colour around them; a
    non-convex one is filled only inside (its notch is floor); the 30 x 12 m lot sets the axes."""
    _, case = poly_lot
    img, m, ax = _draw(tmp_path, case, title=False, inches=6.0)
    _poly_checks(img, m, ax, render.C_OBST, render.C_FLOOR)
    # the obstacle colour covers the box's and the polygons' area (less their 1 px edge rings)
    box = _real(case.obstacles, case.obstacle_mask)[0]
    area = (box[3] * box[4] + _shoelace(U_SHAPE) + _shoelace(TRIANGLE)) * m.scale(ax) ** 2
    count = near(img, render.C_OBST, 3).sum()
    assert 0.8 * area < count < 1.02 * area, (count, area)
    # the outline runs along the notch's inner edges (x = 20 and x = 24, y 4..10)
    ys = np.linspace(4.5, 9.5, 10)
    r, c = m.px(ax, np.r_[np.full(10, 20.0), np.full(10, 24.0)], np.r_[ys, ys])
    assert found_at(img, r, c, render.C_OBST_EDGE, 30).mean() > 0.9
    # the axes follow case.lot: 30 m wide, 12 m high (plus the wall), walls at x = 30 and y = 12
    assert ax.get_xlim() == pytest.approx((-render.WALL - 0.1, 30.0 + render.WALL + 0.1))
    assert ax.get_ylim() == pytest.approx((-render.WALL - 0.1, 12.0 + render.WALL + 0.1))
    r, c = m.px(ax, [30.18, 15.0, 28.0], [6.0, 12.18, 11.0])
    assert np.all(near(img[r[:2], c[:2]], render.C_WALL, 2)) and near(img[r[2], c[2]], render.C_FLOOR, 2)
    assert [float(t) for t in ax.get_xticks()] == [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
    assert [float(t) for t in ax.get_yticks()] == [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0]


def test_polygons_in_every_figure_kind(tmp_path, poly_lot, saved):
    """A grid (render_cases, with a trajectory beside a bare lot), the CLI and a GIF draw the
    polygons too, each at its place."""
    path, case = poly_lot
    out = tmp_path / "grid.png"
    render.render_cases([case, case], [_forward_then_reverse(), None], out)
    img = read_rgb(out)
    fig = saved[-1]
    m = Mapping(fig, img.shape)
    panels = _panels(fig)
    assert len(panels) == 2
    for ax in panels:
        _poly_checks(img, m, ax, render.C_OBST, render.C_FLOOR)
    assert img.shape[0] < 0.6 * img.shape[1]              # wide lots: panels less tall than wide

    gif = tmp_path / "poly.gif"
    render.animate(case, _forward_then_reverse(), gif, max_frames=3, dpi=60)
    fig = saved[-1]
    (ax,) = fig.axes
    last = read_rgb(gif, 2)
    m = Mapping(fig, last.shape)
    _poly_checks(last, m, ax, render.C_OBST, render.C_FLOOR, tol=10)   # GIF palette


def _tpcap_csv(path, x0=-16.0, y0=-13.0):
    """A TPCAP CSV in the frame shifted by ``(x0, y0)``: start (x0 + 2, y0 + 5, 0), goal
    (x0 + 8, y0 + 1, 0), a rectangle ahead of the goal and a U (non-convex). The planning area
    runs from (x0 - 6, y0 - 7) to (x0 + 16, y0 + 13): in the case's frame (that corner at 0, 0)
    the start is at (8, 12), the goal at (14, 8), the U as :data:`TPCAP_U` and the rectangle
    :data:`TPCAP_RECT`."""
    ox, oy = x0 - 6.0, y0 - 7.0
    polygons = [TPCAP_RECT, TPCAP_U[::-1]]                    # either orientation
    values = [x0 + 2.0, y0 + 5.0, 0.0, x0 + 8.0, y0 + 1.0, 0.0, len(polygons)] + [len(p) for p in polygons]
    for p in polygons:
        for x, y in p:
            values += [x + ox, y + oy]
    path.write_text(",".join(repr(float(v)) for v in values) + "\n")
    return path


TPCAP_RECT = [(18.5, 6.5), (21.0, 6.5), (21.0, 9.5), (18.5, 9.5)]
TPCAP_U = [(2.0, 1.0), (9.0, 1.0), (9.0, 6.0), (7.5, 6.0), (7.5, 2.5), (3.5, 2.5), (3.5, 6.0), (2.0, 6.0)]


def _tpcap_case(tmp_path, **kw):
    (case,) = jaxpark.load_cases(_tpcap_csv(tmp_path / "Synth.csv", **kw))
    assert case.scenario == "tpcap" and tuple(np.asarray(case.lot)) == pytest.approx((22.0, 20.0))
    return case


def test_tpcap_case_style(tmp_path):
    """A TPCAP case in the competition's look: white planning area with a black border on a grey
    surround, dark obstacles (the U's notch bare), the start and goal footprints outlined in
    their colours, and ticks in the CSV's frame."""
    case = _tpcap_case(tmp_path)
    img, m, ax = _draw(tmp_path, case, dpi=100, inches=6.0)
    assert ax.get_title() == "Synth (tpcap)"
    # the area's border along its four sides (and not inside or outside it)
    s = np.linspace(1.0, 21.0, 30)
    t = np.linspace(1.0, 19.0, 30)
    for xs, ys in ((s, np.zeros(30)), (s, np.full(30, 20.0)), (np.zeros(30), t), (np.full(30, 22.0), t)):
        r, c = m.px(ax, xs, ys)
        hit = found_at(img, r, c, render.C_TP_AREA, 40)
        assert hit.mean() > 0.9, hit.mean()
    r, c = m.px(ax, [11.0, 11.0, 11.0, -0.6, 22.6], [19.5, 20.6, 0.4, 10.0, 10.0])
    assert near(img[r[0], c[0]], render.C_TP_FLOOR, 2) and near(img[r[2], c[2]], render.C_TP_FLOOR, 2)
    assert np.all(near(img[r[[1, 3, 4]], c[[1, 3, 4]]], render.C_TP_OUTSIDE, 2))
    # obstacles: filled dark, the U's notch bare
    inside = [(19.75, 8.0), (20.5, 7.0), (2.75, 4.0), (8.25, 4.0), (5.5, 1.75)]
    r, c = m.px(ax, *np.asarray(inside).T)
    assert np.all(near(img[r, c], render.C_TP_OBST, 3)), img[r, c]
    r, c = m.px(ax, [5.5, 4.5, 6.5], [4.5, 3.0, 5.8])
    assert np.all(near(img[r, c], render.C_TP_FLOOR, 3)), img[r, c]
    # the start and goal footprints outlined (the TPCAP car: 4.689 m x 1.942 m)
    for pose, colour in (((8.0, 12.0, 0.0), render.C_TP_START), ((14.0, 8.0, 0.0), render.C_TP_GOAL)):
        foot = render._footprints(case, *pose)[0]
        assert foot[3] == pytest.approx(4.689) and foot[4] == pytest.approx(1.942)
        pts = _edge_points(foot)
        pts = pts[np.abs(pts[:, 1] - pose[1]) > 0.3]          # off the heading arrow
        r, c = m.px(ax, pts[:, 0], pts[:, 1])
        assert found_at(img, r, c, colour, 12).mean() > 0.95, colour
    # ticks in the file's frame: the area's corner is at (-22, -20) there
    ox, oy = case.origin
    assert (ox, oy) == pytest.approx((-22.0, -20.0))
    labels = [float(t.get_text().replace("−", "-")) for t in ax.get_xticklabels()]
    np.testing.assert_allclose(np.asarray(ax.get_xticks()) + ox, labels)
    assert labels == [-20.0, -15.0, -10.0, -5.0, 0.0]
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"


def test_tpcap_far_origin_labels_offsets(tmp_path):
    """Near 1e9 m the ticks are offsets from the origin, and the axis labels say so."""
    case = _tpcap_case(tmp_path, x0=4484378811.0, y0=-354286007.0)
    assert case.origin == pytest.approx((4484378805.0, -354286014.0), abs=1e-6)
    fig, ax = plt.subplots()
    render.draw_case(ax, case)
    assert "x₀ = 4484378805.000 m" in ax.get_xlabel() and "y₀ = -354286014.000 m" in ax.get_ylabel()
    labels = [float(t.get_text().replace("−", "-")) for t in ax.get_xticklabels()]
    np.testing.assert_allclose(ax.get_xticks(), labels)
    assert labels[0] == 0.0 and labels[-1] == 20.0
    plt.close(fig)


def _tpcap_traj(case, n_forward=40):
    """Forward along y = 12 from the start at 1 m/s, then 1 s in reverse (not at the goal)."""
    xs = np.r_[8.0 + 0.1 * np.arange(n_forward + 1), 8.0 + 0.1 * n_forward - 0.1 * np.arange(1, 11)]
    v = np.r_[np.ones(n_forward), 0.0, -np.ones(10)]
    return _straight(8.0, 12.0, xs, v)


def test_tpcap_trajectory_title_and_footprints(tmp_path):
    """With a trajectory: footprints along it every 0.5 s, the rear-axle path, and a title with
    the TPCAP verdict ("failed" here: it does not reach the goal), length and gear changes."""
    case = _tpcap_case(tmp_path)
    tr = _tpcap_traj(case)
    img, m, ax = _draw(tmp_path, case, tr, dpi=100, inches=6.0)
    title = ax.get_title().splitlines()
    assert title[0] == "Synth · hand"
    assert title[1].startswith("failed") and "5.0 m" in title[1] and "1 gear change" in title[1]
    assert to_rgb(ax.title.get_color()) == to_rgb(render.C_FAIL)
    # the path on y = 12 (forward blue from 8.3 to 11.7 m, the reverse drawn over it from 11)
    r, c = m.px(ax, np.linspace(8.3, 10.7, 10), 12.0)
    assert np.all(near(img[r, c], render.C_FORWARD, 3)), img[r, c]
    # a footprint every 0.5 s: the rear edge of the one at t = 0.5 s (rear axle 8.5 m) is an
    # outline across the path, away from the start's
    rear = 8.5 - 0.929
    r, c = m.px(ax, np.full(6, rear), np.linspace(11.2, 12.8, 6)[[0, 1, 4, 5]].tolist() + [11.3, 12.7])
    faint = over(render.C_FORWARD, 0.55, render.C_TP_FLOOR)            # drawn with alpha 0.55
    assert np.all(found_at(img, r, c, faint, 8, r=1))
    r, c = m.px(ax, np.full(6, rear - 0.25), np.linspace(11.2, 12.8, 6)[[0, 1, 4, 5]].tolist() + [11.3, 12.7])
    assert np.all(near(img[r, c], render.C_TP_FLOOR, 2))                # none between (0.25 s)

    # A path that ends at the goal, stopped: "success ✓" in green. (Straight to the goal's line:
    # a trajectory that starts at the start is not needed for the title, only for drivability.)
    goal_case = case.replace(start=np.asarray([10.0, 8.0, 0.0], np.float32))
    xs = 10.0 + 0.1 * np.arange(41)
    ok = _straight(10.0, 8.0, xs, np.r_[np.ones(40), 0.0])
    fig, ax = plt.subplots()
    render.draw_case(ax, goal_case, ok)
    assert ax.get_title().splitlines()[1].startswith("success ✓") and "0 gear changes" in ax.get_title()
    assert to_rgb(ax.title.get_color()) == to_rgb(render.C_OK)
    plt.close(fig)


def test_cli_tpcap_csv(tmp_path, saved, capsys):
    """``--cases CASE.csv`` draws the TPCAP case (its border, its obstacles); with
    ``--method hybrid_astar`` it plans and draws the trajectory, titled with the verdict."""
    csv = _tpcap_csv(tmp_path / "Synth.csv")
    img, fig, m = _render_png(["--cases", str(csv)], tmp_path / "synth.png", saved)
    (ax,) = _panels(fig)
    assert ax.get_title() == "Synth (tpcap)"
    r, c = m.px(ax, np.linspace(1.0, 21.0, 30), np.zeros(30))
    assert found_at(img, r, c, render.C_TP_AREA, 40).mean() > 0.9
    r, c = m.px(ax, [19.75, 5.5], [8.0, 1.75])
    assert np.all(near(img[r, c], render.C_TP_OBST, 3))
    saved.clear()

    out = tmp_path / "planned.png"
    assert render.main(["--cases", str(csv), "--method", "hybrid_astar", "--out", str(out)]) == 0
    _assert_png(out)
    (fig,) = saved
    (ax,) = _panels(fig)
    title = ax.get_title().splitlines()
    assert title[0] == "Synth · hybrid_astar"
    assert title[1].startswith(("success ✓", "failed")) and "plan " in title[1] and "gear change" in title[1]
    line = next(l for l in capsys.readouterr().out.splitlines() if l.strip().startswith("Synth"))
    assert "tpcap_success=" in line


def test_cli_tpcap_planner_failure_is_drawn(tmp_path, saved, capsys, monkeypatch):
    """A planner that fails (a partial path) or raises: the picture is still written, "failed"
    in the title, exit status 0; a raise is reported on stderr."""
    from jaxpark.planners import dispatch

    csv = _tpcap_csv(tmp_path / "Synth.csv")
    (case,) = jaxpark.load_cases(csv)
    partial = dataclasses.replace(_tpcap_traj(case), method="hybrid_astar", success=False,
                                  info={"failure": "open list exhausted"})

    def planner(run):
        return lambda method, **kw: dispatch.Planner(method=method, config={}, run=run)

    monkeypatch.setattr(dispatch, "make_planner", planner(lambda p, cs: iter([partial])))
    out = tmp_path / "failed.png"
    assert render.main(["--cases", str(csv), "--method", "hybrid_astar", "--out", str(out)]) == 0
    _assert_png(out)
    (ax,) = _panels(saved[-1])
    assert ax.get_title().splitlines()[1].startswith("failed")
    assert "open list exhausted" in capsys.readouterr().out
    img = read_rgb(out)
    m = Mapping(saved[-1], img.shape)
    r, c = m.px(ax, np.linspace(8.3, 10.7, 10), 12.0)            # the partial path is drawn
    assert np.all(found_at(img, r, c, render.C_FORWARD, 6))

    def boom(p, cs):
        raise RuntimeError("polygons not supported")
        yield

    monkeypatch.setattr(dispatch, "make_planner", planner(boom))
    out = tmp_path / "raised.png"
    assert render.main(["--cases", str(csv), "--method", "hybrid_astar", "--out", str(out)]) == 0
    _assert_png(out)
    (ax,) = _panels(saved[-1])
    assert ax.get_title().splitlines()[1].startswith("failed")
    err = capsys.readouterr().err
    assert "failed on case 'Synth': RuntimeError: polygons not supported" in err


def test_cli_tpcap_trajectory_in_either_frame(tmp_path, saved):
    """``--trajectory`` of a TPCAP case may be in the case's frame or in the CSV's (shifted by
    ``case.origin``, as ``Trajectory.shifted`` writes it): either is drawn at the same place."""
    csv = _tpcap_csv(tmp_path / "Synth.csv")
    (case,) = jaxpark.load_cases(csv)
    tr = _tpcap_traj(case)
    for name, saved_tr in (("case", tr), ("file", tr.shifted(case.origin))):
        path = tmp_path / f"{name}.csv"
        saved_tr.save_csv(path)
        saved.clear()
        img, fig, m = _render_png(["--cases", str(csv), "--trajectory", str(path)], tmp_path / f"{name}.png", saved)
        (ax,) = _panels(fig)
        r, c = m.px(ax, np.linspace(8.3, 10.7, 10), 12.0)
        assert np.all(found_at(img, r, c, render.C_FORWARD, 6)), name


def test_help_mentions_tpcap(capsys):
    with pytest.raises(SystemExit):
        render.main(["--help"])
    assert "TPCAP" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------
# Learning curves.

def _write_metrics(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in rows))
    return path


def _line_rows(img, m, ax, colour, xs, tol=40):
    """Per pixel column ``xs`` (in data x): the mean row of the ``colour`` pixels in ``ax``."""
    rs, cs = m.region(ax)
    mask = near(img, colour, tol)
    _, cols = m.px(ax, xs, np.zeros_like(xs))
    out = []
    for c in cols:
        rows = np.nonzero(mask[rs, c])[0]
        out.append(rows.mean() + rs.start if rows.size else np.nan)
    return np.asarray(out)


def test_learning_curves(tmp_path, saved):
    """One run: strict success rising, return falling then rising, alpha decaying (log axis),
    against env steps (top row) and wall time (bottom row): the line is at the metric's height."""
    steps = 1000.0 * np.arange(1, 9)
    wall = 30.0 * np.arange(1, 9)
    strict = np.linspace(0.05, 0.85, 8)
    ret = np.array([-5.0, -7.0, -9.0, -8.0, -6.0, -4.0, -2.0, -1.0])
    alpha = 0.2 * np.exp(-0.5 * np.arange(8))
    rows = [{"step": float(s), "wall_s": float(w), "strict_success": float(k), "return": float(g),
             "alpha": float(a), "losses": {"critic_loss": 1.0 / (i + 1)}}
            for i, (s, w, k, g, a) in enumerate(zip(steps, wall, strict, ret, alpha))]
    rows.append({"step": 9000.0, "wall_s": 270.0, "alpha": float("nan")})  # DQN logs NaN alpha: left out
    run = _write_metrics(tmp_path / "run_a" / "metrics.jsonl", rows)
    img, fig, m = _render_png(["--metrics", str(run)], tmp_path / "curves.png", saved)
    axes = np.array(fig.axes).reshape(2, 3)
    colour = plt.rcParams["axes.prop_cycle"].by_key()["color"][0]   # the first run's colour
    for row, xdata in ((0, steps), (1, wall / 60.0)):
        for col, ydata in ((0, strict), (1, ret), (2, alpha)):
            ax = axes[row, col]
            # a marker of the line at every logged point: the height is the metric's
            r, c = m.px(ax, xdata, ydata)
            assert np.all(found_at(img, r, c, colour, 40)), (row, col)
            if col == 0:
                continue                                          # the legend sits inside this panel
            # between the points the line's height is the interpolation of its ends (in display
            # space: alpha's axis is logarithmic), and there is nothing else of its colour
            mids = 0.5 * (xdata[:-1] + xdata[1:])
            got = _line_rows(img, m, ax, colour, mids)
            np.testing.assert_allclose(got, 0.5 * (r[:-1] + r[1:]), atol=2.5, err_msg=f"panel {row, col}")
        # rising strict success: its colour is higher (smaller row) on the right than on the left
        r, _ = m.px(axes[row, 0], xdata[[0, -1]], strict[[0, -1]])
        assert r[1] < r[0] - 100
        # decaying alpha on a log axis: equal ratios give equal steps down
        r, _ = m.px(axes[row, 2], xdata, alpha)
        np.testing.assert_allclose(np.diff(r), np.diff(r)[0], atol=1.01)
        assert np.diff(r)[0] > 5
    assert axes[0, 2].get_yscale() == "log"
    assert axes[0, 0].get_ylim() == pytest.approx((-0.03, 1.03))


def test_learning_curves_two_runs_and_missing_metric(tmp_path, saved):
    """Two runs get two colours; a metric a run does not log is left out ("not logged" panel)."""
    a = _write_metrics(tmp_path / "a" / "metrics.jsonl",
                       [{"env_steps": 1000 * i, "elapsed_s": 10.0 * i, "eval": {"strict_success": 0.1 * i}}
                        for i in range(1, 6)])
    b = _write_metrics(tmp_path / "b" / "metrics.jsonl",
                       [{"env_steps": 1000 * i, "elapsed_s": 10.0 * i, "eval": {"strict_success": 0.9 - 0.1 * i}}
                        for i in range(1, 6)])
    out = render.plot_learning_curves([a, b], tmp_path / "two.png", labels=["rising", "falling"])
    img = read_rgb(out)
    (fig,) = saved
    m = Mapping(fig, img.shape)
    axes = np.array(fig.axes).reshape(2, 3)
    c0, c1 = plt.rcParams["axes.prop_cycle"].by_key()["color"][:2]
    x = 1000.0 * np.arange(1, 6)
    for colour, y in ((c0, 0.1 * np.arange(1, 6)), (c1, 0.9 - 0.1 * np.arange(1, 6))):
        r, c = m.px(axes[0, 0], x, y)
        assert np.all(found_at(img, r, c, colour, 40))
    r_up, _ = m.px(axes[0, 0], x[[0, -1]], [0.1, 0.5])
    r_down, _ = m.px(axes[0, 0], x[[0, -1]], [0.8, 0.4])
    assert r_up[1] < r_up[0] and r_down[1] > r_down[0]
    assert [t.get_text() for t in axes[0, 0].get_legend().get_texts()] == ["rising strict", "falling strict"]
    # no return and no alpha logged: those panels hold no line of either colour
    for ax in (axes[0, 1], axes[0, 2], axes[1, 1], axes[1, 2]):
        assert not ax.get_lines()
        assert [t.get_text() for t in ax.texts] == ["not logged"]
        for colour in (c0, c1):
            assert near(img[m.region(ax)], colour, 40).sum() == 0


def test_learning_curves_warn_when_nothing_is_known(tmp_path):
    p = _write_metrics(tmp_path / "r" / "metrics.jsonl", [{"step": 1, "foo": 2.0}])
    with pytest.warns(UserWarning, match="no known metric"):
        render.plot_learning_curves(p, tmp_path / "none.png")
    with pytest.raises(ValueError, match="at least one"):
        render.plot_learning_curves([], tmp_path / "none.png")


def test_read_metrics(tmp_path):
    p = _write_metrics(tmp_path / "metrics.jsonl", [
        {"step": 1000, "strict_success": 0.25, "losses": {"critic_loss": 1.5, "actor": {"loss": -2.0}},
         "name": "run", "done": True, "alpha": float("nan")},
        "",
        "{not json",
        [1, 2, 3],
        {"step": 2000, "strict_success": 0.5},
    ])
    with pytest.warns(UserWarning, match=r"metrics.jsonl:3: skipping a line that is not JSON"):
        records = render.read_metrics(p)
    assert len(records) == 2                                      # blank, broken and non-object lines skipped
    first = records[0]
    # nested objects flattened to a/b keys; strings and booleans dropped; NaN kept (plotting skips it)
    assert set(first) == {"step", "strict_success", "losses/critic_loss", "losses/actor/loss", "alpha"}
    assert first["losses/actor/loss"] == -2.0 and first["step"] == 1000.0 and math.isnan(first["alpha"])
    assert records[1] == {"step": 2000.0, "strict_success": 0.5}
    with pytest.raises(FileNotFoundError, match="nope.jsonl"):
        render.read_metrics(tmp_path / "nope.jsonl")

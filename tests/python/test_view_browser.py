"""The web view in a real browser: Playwright drives Debian's chromium (no browser download).

A known scene is served on a free port of 127.0.0.1: Baxter at a fixed q (its URDF collision meshes,
which software WebGL draws in seconds), a cube of human points all in one body region, delta 0.25
with a limiting pair. The test waits for the delta text in the GUI and for the scene to render,
then reads the screenshot's pixels: the region's colour where the cloud projects through the
view's camera, the robot's and the capsules' colours (gone when their GUI checkbox is unticked in
the page), the red limiting line between the projected pair, the gauge's colour and length. Then it
switches the cloud to per-point delta and changes delta, and checks the picture follows.

Needs /usr/bin/chromium (Debian's package; `make` installs it): skipped with that reason without it.
Launched headless with --no-sandbox --enable-unsafe-swiftshader (software WebGL).
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pytest

import cobotsafe as cs

CHROMIUM = Path("/usr/bin/chromium")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(),
                                reason=f"Debian's chromium is not installed at {CHROMIUM} "
                                       f"(apt-get install chromium; the Makefile installs it)")
sync_api = pytest.importorskip("playwright.sync_api")
pytest.importorskip("viser")
Image = pytest.importorskip("PIL.Image")

from cobotsafe.view import WebView, palette  # noqa: E402

WIDTH, HEIGHT = 1000, 700                       # [px] viewport
CAMERA = ((1.6, -2.4, 1.0), (0.6, 0.0, 0.1))     # [m] position, look-at
CENTRE = np.array([0.9, -0.3, 0.0])             # [m] centre of the cube of human points
HALF = 0.08                                     # [m] half side of the cube
REGION = "upper_arm"                            # every point's region: #117733
RENDER_TIMEOUT = 60.0                           # [s] first render of software WebGL on a busy 2-core VM


def _project(view, X: np.ndarray) -> np.ndarray:
    """(n, 2) pixel coordinates of world points X (n, 3) [m] through the view's camera (+z up, vertical fov)."""
    cam = view.server.initial_camera
    P, L = np.asarray(cam.position), np.asarray(cam.look_at)
    f = (L - P) / np.linalg.norm(L - P)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.atleast_2d(X) - P
    scale = (HEIGHT / 2) / np.tan(cam.fov / 2)
    z = d @ f
    return np.stack([WIDTH / 2 + (d @ r) / z * scale, HEIGHT / 2 - (d @ u) / z * scale], axis=1)


def _mask(img: np.ndarray, colour, tol: int = 3) -> np.ndarray:
    return np.abs(img - np.asarray(colour, dtype=int)).max(axis=2) <= tol


def _scene_only(img: np.ndarray) -> np.ndarray:
    """The screenshot with the page's overlays painted white: the GUI panel (right), the software-WebGL
    notice (top left) and the axes gizmo (bottom left), whose blues and oranges are not the robot's."""
    out = img.copy()
    out[:, WIDTH - 345:] = 255
    out[:160, :330] = 255
    out[HEIGHT - 70:, :70] = 255
    return out


def _slate(img: np.ndarray) -> np.ndarray:
    """Pixels of the lit slate robot meshes: blue above red, not the GUI's greys or the white background."""
    img = _scene_only(img)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (b > r + 12) & (b >= g) & (b < 235)


def _amber(img: np.ndarray) -> np.ndarray:
    """Pixels of the translucent amber capsules (over white or over slate): red > green > blue, well apart."""
    img = _scene_only(img)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > g + 8) & (g > b + 30) & (r > 120)


def _bar_fraction(img: np.ndarray, bar, colour) -> float:
    """How much of the progress bar's track (`bar`, the root element) is drawn in `colour` (its filled part)."""
    box = bar.bounding_box()
    y0, y1 = int(box["y"]), int(np.ceil(box["y"] + box["height"]))
    x0, x1 = int(box["x"]), int(np.ceil(box["x"] + box["width"]))
    cols = np.nonzero(_mask(img[y0:y1, x0:x1], colour, tol=2).any(axis=0))[0]
    assert len(cols), f"no pixel of the bar is drawn in {colour}"
    return (cols.max() - cols.min() + 1) / box["width"]


class Page:
    def __init__(self, page, out: Path):
        self.page = page
        self.out = out          # where a failing check leaves its last screenshot

    def shot(self) -> np.ndarray:
        return np.asarray(Image.open(io.BytesIO(self.page.screenshot())).convert("RGB")).astype(int)

    def until(self, condition, what: str, timeout: float = 20.0) -> np.ndarray:
        """Screenshots until condition(img) holds twice in a row (the picture settled), else fail with `what`."""
        end = time.monotonic() + timeout
        held = 0
        while True:
            img = self.shot()
            held = held + 1 if condition(img) else 0
            if held >= 2:
                return img
            if time.monotonic() > end:
                path = self.out / "failure.png"
                Image.fromarray(img.astype(np.uint8)).save(path)
                pytest.fail(f"the page never showed {what} within {timeout:.0f} s (last screenshot: {path})")
            time.sleep(0.2)


@pytest.fixture(scope="module")
def scene():
    robot = cs.robots.load("baxter")
    view = WebView(robot, port=0, meshes="collision", camera=CAMERA, point_size=0.012)
    q = 0.5 * (robot.lower + robot.upper)
    rng = np.random.default_rng(7)
    points = CENTRE + rng.uniform(-HALF, HALF, (3000, 3))
    labels = np.full(len(points), cs.region_names().index(REGION))
    a, b = robot.positions(q)
    # the limiting pair: the closest (segment, point) of the cube, found on a fine axis grid
    s = np.linspace(0.0, 1.0, 1001)
    best = (np.inf, 0, 0, 0.0)
    for k in range(len(robot)):
        axis = a[k] + s[:, None] * (b[k] - a[k])
        d = np.linalg.norm(points[:, None] - axis[None], axis=2) - robot.radius[k]
        i, j = np.unravel_index(np.argmin(d), d.shape)
        if d[i, j] < best[0]:
            best = (float(d[i, j]), int(k), int(i), float(s[j]))
    limiting = dict(segment=best[1], point=best[2], s=best[3], distance=best[0])
    view.update(q=q, points=points, labels=labels, point_delta=np.full(len(points), 0.1), delta=0.25,
                limiting=limiting, t=0.0)
    yield view, robot, q, points, labels, limiting, (a, b)
    view.close()


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium, headless, software WebGL (one per module: Playwright's sync API runs one per thread)."""
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                              args=["--no-sandbox", "--enable-unsafe-swiftshader"])
        yield b
        b.close()


def _open(browser, url: str, text: str, out: Path) -> Page:
    """A page on `url`, once the GUI shows `text` and the canvas exists."""
    pg = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
    pg.goto(url)
    pg.get_by_text(text).wait_for(timeout=RENDER_TIMEOUT * 1000)    # the GUI came over the websocket
    pg.locator("canvas").first.wait_for(timeout=RENDER_TIMEOUT * 1000)
    return Page(pg, out)


@pytest.fixture(scope="module")
def page(scene, browser, tmp_path_factory):
    pg = _open(browser, scene[0].url, "δ = 0.250", tmp_path_factory.mktemp("view-browser"))
    yield pg
    pg.page.close()


def test_page_shows_the_scene(scene, page):
    view, robot, q, points, labels, limiting, (a, b) = scene
    region = palette.REGION_COLORS[REGION]
    img = page.until(lambda im: _mask(im, region).sum() > 800, f"the {REGION} colour of the cloud",
                     timeout=RENDER_TIMEOUT)
    # the cloud: its region colour, where the cube projects
    ys, xs = np.nonzero(_mask(img, region))
    corners = CENTRE + HALF * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    box = _project(view, corners)
    centre = _project(view, CENTRE)[0]
    assert abs(xs.mean() - centre[0]) < 15 and abs(ys.mean() - centre[1]) < 15, (xs.mean(), ys.mean(), centre)
    pad = 12        # [px] the points' own size
    inside = ((xs >= box[:, 0].min() - pad) & (xs <= box[:, 0].max() + pad) &
              (ys >= box[:, 1].min() - pad) & (ys <= box[:, 1].max() + pad))
    assert inside.mean() > 0.99
    # the robot meshes (slate) and the capsules (amber), where the robot projects
    robot_px = _slate(img)
    assert robot_px.sum() > 3000 and _amber(img).sum() > 300    # the capsules show where they leave the meshes
    ends = _project(view, np.concatenate([a, b]))
    rys, rxs = np.nonzero(robot_px)
    assert ends[:, 0].min() - 120 < rxs.mean() < ends[:, 0].max() + 120
    # the limiting pair: red pixels along the projected segment from the axis point to the human point
    k, i = limiting["segment"], limiting["point"]
    p0 = a[k] + limiting["s"] * (b[k] - a[k])
    seg = _project(view, np.array([p0, points[i]]))
    red = _mask(img, palette.LIMITING_COLOR, tol=40)
    lo, hi = np.floor(seg.min(axis=0) - 25).astype(int), np.ceil(seg.max(axis=0) + 25).astype(int)
    red_y, red_x = np.nonzero(red[lo[1]:hi[1], lo[0]:hi[0]])
    assert len(red_x) > 15, "no red limiting line where the pair projects"
    v = seg[1] - seg[0]
    w = np.stack([red_x + lo[0], red_y + lo[1]], axis=1) - seg[0]
    t = np.clip(w @ v / (v @ v), 0.0, 1.0)
    off = np.linalg.norm(w - t[:, None] * v, axis=1)
    assert np.median(off) < 6, np.median(off)          # on the projected segment
    assert np.ptp(t) > 0.3, np.ptp(t)   # along it (inside the capsule and the cloud it is hidden or tinted)
    # the gauge: a bar 25 % long in delta's colour
    bar = page.page.locator(".mantine-Progress-root").first
    assert float(bar.locator("[role=progressbar]").get_attribute("aria-valuenow")) == pytest.approx(25.0)
    assert _bar_fraction(img, bar, palette.delta_color(0.25)) == pytest.approx(0.25, abs=0.03)


def test_robot_and_capsule_checkboxes_in_the_page(scene, page):
    view = scene[0]
    before = page.shot()
    slate0, amber0 = _slate(before).sum(), _amber(before).sum()
    page.page.locator("label", has_text="robot meshes").click()
    # the meshes go; the capsules they hid show (amber everywhere the robot was)
    img = page.until(lambda im: _slate(im).sum() < 0.02 * slate0 and _amber(im).sum() > 2 * amber0,
                     "the robot meshes hidden")
    assert view._show_robot.value is False
    amber1 = _amber(img).sum()
    assert _mask(img, palette.REGION_COLORS[REGION]).sum() > 800          # the cloud is still there
    page.page.locator("label", has_text="capsules").click()
    page.until(lambda im: _amber(im).sum() < 0.02 * amber1, "the capsules hidden")
    assert view._show_capsules.value is False
    for name in ("robot meshes", "capsules"):
        page.page.locator("label", has_text=name).click()
    page.until(lambda im: abs(_slate(im).sum() - slate0) < 0.05 * slate0, "the robot and capsules back")
    assert view._show_robot.value is True and view._show_capsules.value is True


def test_colouring_and_delta_change_the_picture(scene, page):
    view, robot, q, points, labels, limiting, _ = scene
    region = palette.REGION_COLORS[REGION]
    before = page.shot()
    n_region = _mask(before, region).sum()
    ys0, xs0 = np.nonzero(_mask(before, region))
    # by per-point delta (0.1 everywhere): the region colour goes, the colormap's colour of 0.1 comes, same place
    view.colouring = "delta"
    low = palette.delta_color(0.1)
    img = page.until(lambda im: _mask(im, region).sum() < 0.05 * n_region and _mask(im, low).sum() > 0.8 * n_region,
                     "the cloud in the delta colour of 0.1")
    ys, xs = np.nonzero(_mask(img, low))
    assert abs(xs.mean() - xs0.mean()) < 5 and abs(ys.mean() - ys0.mean()) < 5
    page.page.get_by_text("δ = 0 (stop)").wait_for(timeout=10_000)           # the legend switched too
    # a new delta: the text, the gauge and the cloud follow
    view.update(q=q, points=points, labels=labels, point_delta=np.full(len(points), 0.9), delta=0.9,
                limiting=limiting, t=0.1)
    page.page.get_by_text("δ = 0.900").wait_for(timeout=10_000)
    high = palette.delta_color(0.9)
    img = page.until(lambda im: _mask(im, high).sum() > 0.8 * n_region and _mask(im, low).sum() < 0.05 * n_region,
                     "the cloud in the delta colour of 0.9")
    bar = page.page.locator(".mantine-Progress-root").first
    assert float(bar.locator("[role=progressbar]").get_attribute("aria-valuenow")) == pytest.approx(90.0)
    assert _bar_fraction(img, bar, high) == pytest.approx(0.9, abs=0.03)
    # back to regions
    view.colouring = "region"
    page.until(lambda im: _mask(im, region).sum() > 0.8 * n_region, "the region colour again")


@pytest.mark.slow
def test_visual_meshes_render(browser, tmp_path):
    """The URDF's visual meshes (413k triangles for Baxter: slow in software WebGL, hence --runslow)."""
    robot = cs.robots.load("baxter")
    with WebView(robot, port=0, meshes="visual", camera=CAMERA) as view:
        q = 0.5 * (robot.lower + robot.upper)
        view.update(q=q, points=CENTRE + np.zeros((1, 3)), labels=[0], delta=1.0, t=0.0)
        page = _open(browser, view.url, "δ = 1.000", tmp_path)
        try:
            img = page.until(lambda im: _slate(im).sum() > 5000, "the visual meshes", timeout=3 * RENDER_TIMEOUT)
            ys, xs = np.nonzero(_slate(img))
            a, b = robot.positions(q)
            ends = _project(view, np.concatenate([a, b]))
            assert ends[:, 0].min() - 150 < xs.mean() < ends[:, 0].max() + 150
        finally:
            page.page.close()

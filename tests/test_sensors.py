"""Pinhole camera as an importance emitter.

The reference model the tests compare against is written here from the camera's
definition (core.scene.PinholeCamera and light-transport doc, section 4), not taken from
core.sensors.pinhole: basis right = forward x up, film at distance 1 with half extent
tan(fov/2) along the fitted axis ('auto': the larger of width*pixel_aspect and height),
the other axis scaled by the film aspect, shift in units of the larger film dimension,
raster origin top-left, crop pixel index row-major within the crop window.

Checked for several cameras (fov along x, along y and auto, non-square, pixel_aspect != 1,
lens shift, crop window, an oblique view):
  * the integral of W_e cos(theta) over all directions is 1 within 1e-3, integrated over
    solid angle with no film-plane parametrisation at all (jittered-stratified directions
    uniform over a cone around the film; standard error measured from independent
    replicates and asserted < 3e-4);
  * every pixel centre's primary ray goes back to that pixel through importance();
  * sample_rays directions land in their pixel at the jittered raster position;
  * W_e is 0 (pixel -1) behind the camera, on the image plane, just off each film edge
    and outside the crop window;
  * pdf_dir = W_e cos(theta), and it is the density sample_rays draws from: the mean of
    1/pdf_dir over sampled rays equals the film's solid angle, computed analytically;
  * raster() of world points agrees with the model and with importance();
  * the image orientation: on the Cornell box camera the red wall (x = 550) is on the left,
    the ceiling at the top.

Breakages seen to fail (each patched into a scratch copy of core/sensors/pinhole.py):
  W_e with cos^3 in place of cos^4 (integral, round trip, pdf); the full frame's area in
  place of the crop window's (integral, pdf: only the cropped cameras); importance()
  without the crop offset (round trip, landing, raster); the y axis flipped or the y shift
  sign flipped (nearly all, and test_shift_moves_the_window); pdf_dir = W_e (landing,
  sampling density); jitter applied as 1 - u along y (landing only); 'auto' ignoring
  pixel_aspect (aspect_auto_y everywhere, test_fov_spans_the_fitted_axis); right = up x
  forward (round trip, raster, test_cornell_orientation); px <= x1 letting importance
  leak one pixel past the right edge (integral, off-film, raster)."""
import numpy as np
import pytest

from core.canonical import cornell_box
from core.scene import PinholeCamera
from core.sensors import Pinhole

CAMERAS = {
    "square_auto": PinholeCamera(position=(0, 0, 0), look_at=(0, 0, 1), width=16, height=16,
                                 fov=np.radians(40)),
    "wide_fov_x": PinholeCamera(position=(0, 0, 0), look_at=(0, 0, 1), width=40, height=24,
                                fov=np.radians(60), fov_axis="x"),
    "tall_fov_y": PinholeCamera(position=(0, 0, 0), look_at=(0, 0, 1), width=24, height=40,
                                fov=np.radians(50), fov_axis="y"),
    "fov_y_on_wide": PinholeCamera(position=(0, 0, 0), look_at=(0, 0, 1), width=36, height=20,
                                   fov=np.radians(35), fov_axis="y"),
    "aspect_auto_x": PinholeCamera(position=(0, 0, 0), look_at=(0, 0, 1), width=30, height=20,
                                   fov=np.radians(45), pixel_aspect=1.5),
    # 20 x 16 pixels but pixel_aspect 0.6: the film is 12 x 16, so 'auto' fits along y
    "aspect_auto_y": PinholeCamera(position=(0, 0, 0), look_at=(0, 0, 1), width=20, height=16,
                                   fov=np.radians(45), pixel_aspect=0.6),
    "shifted": PinholeCamera(position=(0, 0, 0), look_at=(0, 0, 1), width=32, height=18,
                             fov=np.radians(50), fov_axis="x", shift=(0.15, -0.1)),
    "oblique_crop": PinholeCamera(position=(1.0, 2.0, 3.0), look_at=(-2.0, 0.5, 7.0), up=(0.3, 1.0, 0.1),
                                  width=24, height=16, fov=np.radians(55), pixel_aspect=1.25,
                                  shift=(-0.05, 0.08), crop=(5, 3, 17, 11)),
    "crop_column": PinholeCamera(position=(0, 0, 0), look_at=(0, 0, -1), width=20, height=14,
                                 fov=np.radians(30), fov_axis="y", crop=(13, 2, 14, 14)),
}
IDS = list(CAMERAS)


# ----------------------------------------------------------------------------- reference model

class Model:
    """The camera's definition, written independently of core.sensors.pinhole."""

    def __init__(self, cam: PinholeCamera):
        self.pos = np.asarray(cam.position, float)
        f = np.asarray(cam.look_at, float) - self.pos
        self.f = f / np.linalg.norm(f)
        r = np.cross(self.f, np.asarray(cam.up, float))
        self.r = r / np.linalg.norm(r)
        self.u = np.cross(self.r, self.f)
        self.W, self.H = cam.width, cam.height
        film_w, film_h = cam.width * cam.pixel_aspect, float(cam.height)
        axis = cam.fov_axis if cam.fov_axis != "auto" else ("x" if film_w >= film_h else "y")
        t = np.tan(cam.fov / 2)
        if axis == "x":
            self.hw, self.hh = t, t * film_h / film_w
        else:
            self.hw, self.hh = t * film_w / film_h, t
        big = 2 * max(self.hw, self.hh)
        self.cx, self.cy = cam.shift[0] * big, cam.shift[1] * big
        self.crop = tuple(cam.crop) if cam.crop is not None else (0, 0, self.W, self.H)
        x0, y0, x1, y1 = self.crop
        self.cw, self.ch = x1 - x0, y1 - y0
        self.pw, self.ph = 2 * self.hw / self.W, 2 * self.hh / self.H
        self.area = self.cw * self.pw * self.ch * self.ph          # crop window at distance 1

    def plane_of_raster(self, rx, ry):
        return self.cx - self.hw + rx * self.pw, self.cy + self.hh - ry * self.ph

    def dir_of_raster(self, rx, ry):
        x, y = self.plane_of_raster(rx, ry)
        d = x[:, None] * self.r + y[:, None] * self.u + self.f
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def raster_of_dir(self, d):
        z = d @ self.f
        x, y = (d @ self.r) / z, (d @ self.u) / z
        return (x - (self.cx - self.hw)) / self.pw, ((self.cy + self.hh) - y) / self.ph

    def crop_pixels(self):
        """(crop-relative index, full-frame px, py) of every pixel in the crop window."""
        x0, y0, x1, y1 = self.crop
        py, px = np.mgrid[y0:y1, x0:x1]
        px, py = px.ravel(), py.ravel()
        return (py - y0) * self.cw + (px - x0), px, py

    def film_corners_angle(self, axis):
        """Largest angle between `axis` and a corner of the crop window."""
        x0, y0, x1, y1 = self.crop
        rx = np.array([x0, x1, x1, x0], float)
        ry = np.array([y0, y0, y1, y1], float)
        return np.arccos(np.clip(self.dir_of_raster(rx, ry) @ axis, -1, 1)).max()

    def film_solid_angle(self):
        """Analytic solid angle of the crop window's rectangle on the plane at distance 1."""
        x0, y0, x1, y1 = self.crop
        xa, ya = self.plane_of_raster(np.array([x0, x1], float), np.array([y1, y0], float))
        F = lambda x, y: np.arctan(x * y / np.sqrt(1 + x * x + y * y))
        return F(xa[1], ya[1]) - F(xa[0], ya[1]) - F(xa[1], ya[0]) + F(xa[0], ya[0])


def frame_about(f):
    a = np.array([1.0, 0, 0]) if abs(f[0]) < 0.9 else np.array([0, 1.0, 0])
    t = np.cross(f, a)
    t /= np.linalg.norm(t)
    return t, np.cross(f, t)


# ----------------------------------------------------------------------------- tests

@pytest.mark.parametrize("name", IDS)
def test_importance_integrates_to_one(name):
    """int W_e cos(theta) dw = 1 (1e-3) over the crop window, integrated over solid angle.

    Directions are uniform in solid angle over a cone that contains the film, around the ray
    through the crop window's centre: z = cos(theta) and phi jittered-stratified on a
    600 x 600 grid (1200 x 1200 for a one-pixel strip), so dw = dz dphi exactly. The
    estimate is Omega_cone * mean(W_e cos). Only strata cut by the film's edges contribute
    variance; the standard error, measured from 6 independent replicates, must be < 3e-4
    (it is 3e-5 to 1.1e-4 here). Catches a wrong power of cos in W_e, a wrong film area
    (e.g. the full frame's under a crop), W_e leaking outside the film."""
    cam = CAMERAS[name]
    pin, model = Pinhole(cam), Model(cam)
    x0, y0, x1, y1 = model.crop
    axis = model.dir_of_raster(np.array([(x0 + x1) / 2]), np.array([(y0 + y1) / 2]))[0]
    theta_max = min(model.film_corners_angle(axis) + np.radians(2), np.radians(89))
    z_min = np.cos(theta_max)
    omega = 2 * np.pi * (1 - z_min)
    n = 600 if min(model.cw, model.ch) > 2 else 1200     # a thin strip needs finer strata
    t, b = frame_about(axis)
    rng = np.random.default_rng(5)
    estimates = []
    for _ in range(6):
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        z = z_min + (1 - z_min) * (i.ravel() + rng.random(n * n)) / n
        phi = 2 * np.pi * (j.ravel() + rng.random(n * n)) / n
        s = np.sqrt(np.maximum(0, 1 - z * z))
        d = (s * np.cos(phi))[:, None] * t + (s * np.sin(phi))[:, None] * b + z[:, None] * axis
        we, _, cos = pin.importance(d.astype(np.float32))
        estimates.append(omega * np.mean(we * np.maximum(cos, 0)))
    estimates = np.array(estimates)
    se = estimates.std(ddof=1) / np.sqrt(len(estimates))
    assert se < 3e-4, f"standard error {se} too large to test to 1e-3"
    assert abs(estimates.mean() - 1) < 1e-3, f"int W_e cos dw = {estimates.mean()} +- {se}"


@pytest.mark.parametrize("name", IDS)
def test_pixel_centres_round_trip(name):
    """Each crop pixel's centre ray (sample_rays with u = 0.5) is the model's direction
    through that pixel centre, and importance() returns that pixel with W_e = 1/(A cos^4);
    raster() of a point along the ray is the pixel centre. Catches a missing crop offset, a
    flipped axis, a wrong shift or fov, a fov fitted along the wrong axis."""
    cam = CAMERAS[name]
    pin, model = Pinhole(cam), Model(cam)
    idx, px, py = model.crop_pixels()
    o, d, cos = pin.sample_rays(idx, np.full((len(idx), 2), 0.5, np.float32))
    expect = model.dir_of_raster(px + 0.5, py + 0.5)
    np.testing.assert_allclose(d, expect, atol=2e-6)
    np.testing.assert_allclose(o, np.broadcast_to(model.pos, o.shape), atol=1e-6)
    np.testing.assert_allclose(cos, expect @ model.f, rtol=1e-5)
    we, pixel, _ = pin.importance(d)
    np.testing.assert_array_equal(pixel, idx)
    np.testing.assert_allclose(we, 1 / (model.area * (expect @ model.f) ** 4), rtol=1e-4)
    rx, ry = pin.raster((model.pos + 2.5 * expect).astype(np.float32))
    np.testing.assert_allclose(rx, px + 0.5, atol=1e-3)
    np.testing.assert_allclose(ry, py + 0.5, atol=1e-3)


@pytest.mark.parametrize("name", IDS)
def test_sampled_rays_land_in_their_pixel(name):
    """sample_rays with random pixels and jitter u: the ray passes through raster position
    pixel + u (model and raster()), importance() gives back the pixel, pdf_dir = W_e cos.
    Catches jitter applied with the wrong sign or scale, or to the wrong axis."""
    cam = CAMERAS[name]
    pin, model = Pinhole(cam), Model(cam)
    rng = np.random.default_rng(6)
    n = 4000
    idx = rng.integers(0, model.cw * model.ch, n)
    u = (0.01 + 0.98 * rng.random((n, 2))).astype(np.float32)   # stay off the pixel borders
    _, d, _ = pin.sample_rays(idx, u)
    px = model.crop[0] + idx % model.cw
    py = model.crop[1] + idx // model.cw
    rx, ry = model.raster_of_dir(d.astype(np.float64))
    np.testing.assert_allclose(rx, px + u[:, 0], atol=2e-3)
    np.testing.assert_allclose(ry, py + u[:, 1], atol=2e-3)
    rx2, ry2 = pin.raster((model.pos + 3.0 * d).astype(np.float32))
    np.testing.assert_allclose(rx2, px + u[:, 0], atol=2e-3)
    np.testing.assert_allclose(ry2, py + u[:, 1], atol=2e-3)
    we, pixel, cos = pin.importance(d)
    np.testing.assert_array_equal(pixel, idx)
    np.testing.assert_allclose(pin.pdf_dir(d), we * cos, rtol=1e-6)
    np.testing.assert_allclose(pin.pdf_dir(d), 1 / (model.area * (d.astype(np.float64) @ model.f) ** 3), rtol=1e-4)


@pytest.mark.parametrize("name", IDS)
def test_pdf_dir_is_the_sampling_density(name):
    """E[1/pdf_dir(d)] over sample_rays (uniform crop pixel, uniform jitter) equals the
    crop window's solid angle, computed analytically (sum of corner terms
    atan(xy / sqrt(1 + x^2 + y^2))). 200k samples; the tolerance is 4 standard errors of
    the sample mean (measured) plus 1e-5 relative for float32 directions. Catches pdf_dir
    with the wrong power of cos or area, i.e. a pdf that is not sample_rays' density."""
    cam = CAMERAS[name]
    pin, model = Pinhole(cam), Model(cam)
    rng = np.random.default_rng(7)
    n = 200_000
    idx = rng.integers(0, model.cw * model.ch, n)
    _, d, _ = pin.sample_rays(idx, rng.random((n, 2), dtype=np.float32))
    inv = 1 / pin.pdf_dir(d)
    est, se = inv.mean(), inv.std(ddof=1) / np.sqrt(n)
    omega = model.film_solid_angle()
    assert abs(est - omega) < 4 * se + 1e-5 * omega, f"E[1/pdf] = {est} +- {se}, solid angle {omega}"


@pytest.mark.parametrize("name", IDS)
def test_zero_importance_off_the_film(name):
    """W_e = 0, pixel = -1 (and pdf_dir = 0): behind the camera, on the image plane
    (cos = 0), just outside each edge of the crop window (0.02 px), and on every full-frame
    pixel outside the crop window. Just inside each edge W_e > 0."""
    cam = CAMERAS[name]
    pin, model = Pinhole(cam), Model(cam)
    idx, px, py = model.crop_pixels()
    centre = model.dir_of_raster(px + 0.5, py + 0.5)
    dirs = [-centre]                                                    # behind
    t, b = frame_about(model.f)
    phi = np.linspace(0, 2 * np.pi, 17)
    dirs.append(np.cos(phi)[:, None] * t + np.sin(phi)[:, None] * b)    # in the image plane
    x0, y0, x1, y1 = model.crop
    ys = np.linspace(y0 + 0.01, y1 - 0.01, 25)
    xs = np.linspace(x0 + 0.01, x1 - 0.01, 25)
    e = 0.02
    outside = [(np.full_like(ys, x0 - e), ys), (np.full_like(ys, x1 + e), ys),
               (xs, np.full_like(xs, y0 - e)), (xs, np.full_like(xs, y1 + e))]
    inside = [(np.full_like(ys, x0 + e), ys), (np.full_like(ys, x1 - e), ys),
              (xs, np.full_like(xs, y0 + e)), (xs, np.full_like(xs, y1 - e))]
    dirs += [model.dir_of_raster(rx, ry) for rx, ry in outside]
    # every full-frame pixel centre outside the crop window
    fy, fx = np.mgrid[0:model.H, 0:model.W]
    out_crop = ~((fx >= x0) & (fx < x1) & (fy >= y0) & (fy < y1))
    if out_crop.any():
        dirs.append(model.dir_of_raster(fx[out_crop] + 0.5, fy[out_crop] + 0.5))
    d = np.concatenate(dirs).astype(np.float32)
    we, pixel, _ = pin.importance(d)
    assert np.all(we == 0), f"{np.count_nonzero(we)} off-film directions have importance"
    assert np.all(pixel == -1)
    assert np.all(pin.pdf_dir(d) == 0)
    d_in = np.concatenate([model.dir_of_raster(rx, ry) for rx, ry in inside]).astype(np.float32)
    we_in, pixel_in, _ = pin.importance(d_in)
    assert np.all(we_in > 0) and np.all(pixel_in >= 0)


@pytest.mark.parametrize("name", IDS)
def test_raster_of_points(name):
    """raster() of random world points in front of the camera equals the model's raster
    position, and floor(raster) is the pixel importance() reports for the direction to the
    point (where that lies in the crop window, else -1)."""
    cam = CAMERAS[name]
    pin, model = Pinhole(cam), Model(cam)
    rng = np.random.default_rng(8)
    n = 5000
    rx0 = rng.uniform(-3, model.W + 3, n)
    ry0 = rng.uniform(-3, model.H + 3, n)
    dist = rng.uniform(0.5, 20, n)
    pts = model.pos + dist[:, None] * model.dir_of_raster(rx0, ry0)
    rx, ry = pin.raster(pts.astype(np.float32))
    np.testing.assert_allclose(rx, rx0, atol=2e-3)
    np.testing.assert_allclose(ry, ry0, atol=2e-3)
    # pixel agreement away from borders (float32 rounding may move a point by ~1e-4 px)
    away = (np.abs(rx0 - np.round(rx0)) > 0.01) & (np.abs(ry0 - np.round(ry0)) > 0.01)
    w = pts[away] - model.pos
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    _, pixel, _ = pin.importance(w.astype(np.float32))
    fx, fy = np.floor(rx0[away]).astype(int), np.floor(ry0[away]).astype(int)
    x0, y0, x1, y1 = model.crop
    on = (fx >= x0) & (fx < x1) & (fy >= y0) & (fy < y1)
    expect = np.where(on, (fy - y0) * model.cw + (fx - x0), -1)
    np.testing.assert_array_equal(pixel, expect)


def test_fov_spans_the_fitted_axis():
    """The fov is the full angle across the fitted axis: the ray at fov/2 from the axis,
    towards the right (fov_axis x) or the top (fov_axis y), lands on that film edge; with
    'auto' the fitted axis is the larger of width*pixel_aspect and height."""
    for name, cam, axis in (("x", CAMERAS["wide_fov_x"], "x"), ("y", CAMERAS["tall_fov_y"], "y"),
                            ("y on wide", CAMERAS["fov_y_on_wide"], "y"),
                            ("auto x", CAMERAS["aspect_auto_x"], "x"), ("auto y", CAMERAS["aspect_auto_y"], "y")):
        pin, model = Pinhole(cam), Model(cam)
        a = cam.fov / 2
        side = model.r if axis == "x" else model.u
        d = np.cos(a) * model.f + np.sin(a) * side
        rx, ry = pin.raster((model.pos + d)[None].astype(np.float32))
        if axis == "x":
            assert abs(rx[0] - cam.width) < 1e-3 and abs(ry[0] - cam.height / 2) < 1e-3, name
        else:
            assert abs(ry[0]) < 1e-3 and abs(rx[0] - cam.width / 2) < 1e-3, name


def test_shift_moves_the_window():
    """A positive x shift moves the film window right (the view axis lands left of the
    centre), a negative y shift moves it down (the axis lands above the centre), each by
    shift x the larger film dimension."""
    cam = CAMERAS["shifted"]
    pin, model = Pinhole(cam), Model(cam)
    rx, ry = pin.raster((model.pos + model.f)[None].astype(np.float32))
    big = 2 * max(model.hw, model.hh)
    assert rx[0] == pytest.approx(cam.width / 2 - cam.shift[0] * big / model.pw, abs=1e-3)
    assert ry[0] == pytest.approx(cam.height / 2 + cam.shift[1] * big / model.ph, abs=1e-3)
    assert rx[0] < cam.width / 2 and ry[0] < cam.height / 2


def test_cornell_orientation():
    """The Cornell box seen from its official camera: the red wall (x = 556) on the left of
    the image, the green wall (x = 0) on the right, the ceiling at the top (row 0 first)."""
    scene = cornell_box(32, 32)
    pin = Pinhole(scene.camera)
    rx, ry = pin.raster(np.array([[550, 273, 300], [5, 273, 300], [278, 545, 300]], np.float32))
    assert rx[0] < 16 < rx[1], "red wall must be on the left, green on the right"
    assert ry[2] < 16, "ceiling must be at the top"

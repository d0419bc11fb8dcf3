"""An independent test corpus: frames of a dish drawn another way, with exact truth.

Nothing here shares drawing code with ``vision.camera``: the scene is a
pinhole camera (perspective, a slight tilt) above a dish whose floor, wall,
spheres and shadows are shaded by a lighting model, sampled per pixel on a
sub-pixel grid, with vignetting, Poisson (shot) noise and read noise, and
optionally written through a real video codec and read back. It exists to
measure the tracker on video it was not tuned on.

The model (all lengths mm in the dish frame, x right, y up, z up from the floor)
-------------------------------------------------------------------------------
Camera
    A pinhole at height D above the dish centre looking down, tilted by
    ``tilt_deg`` (about the image x and y axes), focal length chosen so that
    the floor at the dish centre has ``px_per_mm``; the dish centre lands at
    ``center_px``. A plane z = h maps to the image by the homography
    H_h = K R diag(1, -1, D - h) (``homography``).
Light
    A distant light at azimuth ``light_azimuth_deg`` and elevation
    ``light_elevation_deg`` plus ambient light. Lambertian floor, wall and
    spheres with a Blinn-Phong specular term (the polished tracer has a
    strong, narrow one; the white spheres a weak one); the spheres' rims go
    dark towards the ambient level.
Dish
    The floor (albedo ``floor_albedo``) inside the wall's inner radius R,
    the wall's top a dark ring R .. R + wall_thickness whose shade follows the
    light's azimuth, the wall's shadow on the floor (depth
    ``wall_shadow_depth``, width
    wall_height / tan(elevation) * cos(azimuth difference), soft penumbra)
    and a darkening near the wall (ambient occlusion); outside the wall a
    mid-grey bench.
Spheres
    Drawn as the image of their equator (the circle of radius r at z = r)
    under H_r, each with the soft shadow it casts on the floor (depth
    ``shadow_depth``).
    The truth is the centre of that imaged circle (an ellipse under
    perspective: ``imaged_circle_centre``), averaged over the exposure's
    sub-positions with motion blur.
Sensor
    Vignetting gain 1 - v (rho / rho_corner)^2, optics dust (dark blurred
    specks, multiplicative), a Gaussian defocus (scipy), Poisson noise with
    ``electrons_per_grey`` electrons per grey level plus Gaussian read
    noise, then 8-bit (or ``bit_depth``-bit in a uint16) quantisation.

Public API
----------
LabCamera                 the frozen description above
SETUPS                    named LabCameras: other sizes, scales, off-centre, tilted
CASES                     the frame kinds: free, wall, touching, dust, edge, missing, two
EFFECTS                   camera effects: clean, noise, blur, defocus, mjpeg, mp4v, h264
make_scenes(n, camera, cases, seed) -> Scenes     positions + case labels
render(scenes, camera, effect, seed) -> (frames (T, H, W), truth_px (T, 2))
corpus(n, setups, effects, cases, seed) -> iterator of CorpusClip
encode(frames, path, codec) -> frames read back through vision.io
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import numpy as np

__all__ = ["LabCamera", "SETUPS", "DEFAULT_SETUPS", "HELDOUT_SETUPS", "CASES", "EFFECTS", "Scenes",
           "CorpusClip", "make_scenes", "render", "corpus", "encode", "homography",
           "imaged_circle_centre", "available_codecs", "dish_ellipse", "true_calibration"]


@dataclasses.dataclass(frozen=True)
class LabCamera:
    """A lab camera over a dish (see the module docstring); lengths in mm."""

    width: int = 320
    height: int = 240
    px_per_mm: float = 1.9
    center_px: tuple[float, float] = (171.3, 117.6)
    distance_mm: float = 700.0
    tilt_deg: tuple[float, float] = (0.0, 0.0)
    dish_radius_mm: float = 50.0
    sphere_radius_mm: float = 5.0
    wall_thickness_mm: float = 7.0
    wall_height_mm: float = 8.0
    light_azimuth_deg: float = 130.0
    light_elevation_deg: float = 62.0
    ambient: float = 0.65
    floor_albedo: float = 0.8
    white_albedo: float = 0.85
    tracer_albedo: float = 0.06
    wall_albedo: float = 0.09
    bench_albedo: float = 0.45
    tracer_specular: float = 0.9
    tracer_shininess: float = 80.0
    white_specular: float = 0.15
    white_shininess: float = 20.0
    wall_shadow_depth: float = 0.3
    shadow_depth: float = 0.12
    penumbra_mm: float = 1.5
    vignetting: float = 0.25
    exposure_grey: float = 215.0
    electrons_per_grey: float = 0.0
    read_noise_grey: float = 0.0
    defocus_sigma_px: float = 0.0
    blur_mm: float = 0.0
    bit_depth: int = 8
    samples_per_px: int = 12

    @property
    def light(self) -> np.ndarray:
        az, el = math.radians(self.light_azimuth_deg), math.radians(self.light_elevation_deg)
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])

    def with_(self, **changes) -> "LabCamera":
        return dataclasses.replace(self, **changes)


def homography(cam: LabCamera, height_mm: float = 0.0) -> np.ndarray:
    """3 x 3 map from (x_mm, y_mm, 1) on the plane z = height_mm to image (u, v, w)."""
    ax, ay = (math.radians(t) for t in cam.tilt_deg)
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rot = rx @ ry
    d = cam.distance_mm
    f = cam.px_per_mm * d
    r3 = rot[:, 2]  # where the dish centre's ray goes
    u0 = cam.center_px[0] - f * r3[0] / r3[2]
    v0 = cam.center_px[1] - f * r3[1] / r3[2]
    k = np.array([[f, 0, u0], [0, f, v0], [0, 0, 1.0]])
    m = np.diag([1.0, -1.0, d - height_mm])
    return k @ rot @ m


def imaged_circle_centre(h: np.ndarray, x_mm, y_mm, r_mm) -> np.ndarray:
    """Centre (u, v) px of the ellipse that is the image of a circle under ``h``.

    The circle (x - a)^2 + (y - b)^2 = r^2 is the conic C; its image is
    C' = H^-T C H^-1 and the ellipse's centre solves C'[:2, :2] c = -C'[:2, 2].
    """
    x_mm, y_mm = np.atleast_1d(np.asarray(x_mm, float)), np.atleast_1d(np.asarray(y_mm, float))
    hinv = np.linalg.inv(h)
    out = np.empty((len(x_mm), 2))
    for k, (a, b) in enumerate(zip(x_mm, y_mm)):
        c = np.array([[1.0, 0, -a], [0, 1.0, -b], [-a, -b, a * a + b * b - r_mm * r_mm]])
        ci = hinv.T @ c @ hinv
        out[k] = np.linalg.solve(ci[:2, :2], -ci[:2, 2])
    return out


def _to_plane(hinv: np.ndarray, u: np.ndarray, v: np.ndarray):
    """Image samples (u, v) -> plane (x_mm, y_mm) through the inverse homography."""
    w = hinv[2, 0] * u + hinv[2, 1] * v + hinv[2, 2]
    return ((hinv[0, 0] * u + hinv[0, 1] * v + hinv[0, 2]) / w,
            (hinv[1, 0] * u + hinv[1, 1] * v + hinv[1, 2]) / w)


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _floor_radiance(cam: LabCamera, x, y):
    """Radiance of the dish scene (floor, wall, bench) at plane points, no spheres."""
    L = cam.light
    rho = np.hypot(x, y)
    phi = np.arctan2(y, x)
    lit = cam.ambient + (1 - cam.ambient) * L[2]
    R, Rw = cam.dish_radius_mm, cam.dish_radius_mm + cam.wall_thickness_mm
    inside = rho < R
    # The wall on the light's side shades a band of floor inside it.
    az = math.radians(cam.light_azimuth_deg)
    width = (cam.wall_height_mm / math.tan(math.radians(cam.light_elevation_deg))
             * np.clip(np.cos(phi - az), 0.0, None))
    depth_in = R - rho
    shadow = _smoothstep((width - depth_in) / cam.penumbra_mm + 0.5)
    occlusion = 0.12 * np.exp(-np.clip(depth_in, 0, None) / 2.5)
    floor = cam.floor_albedo * lit * (1 - cam.wall_shadow_depth * shadow) * (1 - occlusion)
    # The wall's top: dark, a little lighter where it faces the light.
    wall = cam.wall_albedo * (cam.ambient + (1 - cam.ambient) * (0.6 + 0.4 * np.cos(phi - az)))
    bench = cam.bench_albedo * lit
    return np.where(inside, floor, np.where(rho < Rw, wall, bench))


@dataclasses.dataclass
class Scenes:
    """Sphere positions for T independent frames (mm, dish frame).

    pos_mm : (T, N, 2), NaN = not drawn; black : (T, N) bool (tracer first);
    vel_dir : (T, N, 2) unit directions of motion (blur); case : (T,) str;
    dust : list of per-frame extra optics dust (u, v, sigma_px, depth) arrays.
    """

    pos_mm: np.ndarray
    black: np.ndarray
    vel_dir: np.ndarray
    case: np.ndarray
    dust: list


CASES = ("free", "wall", "touching", "dust", "edge", "missing", "two")


def make_scenes(n: int, cam: LabCamera, cases=CASES, n_white: int = 10,
                seed: int = 0) -> Scenes:
    """``n`` frames cycling through ``cases``; see ``CASES``.

    free      tracer uniform in the dish
    wall      tracer pressed against the wall (gap 0 .. 0.2 mm)
    touching  tracer touched by two or three white spheres
    dust      a large dust speck on the optics over the tracer's rim
    edge      tracer at the wall where the dish comes closest to the image edge
    missing   no tracer
    two       two black spheres (the frame is ambiguous)
    """
    for c in cases:
        if c not in CASES:
            raise ValueError(f"case {c!r} is not allowed: one of {CASES}")
    rng = np.random.default_rng([seed, 11])
    r, R = cam.sphere_radius_mm, cam.dish_radius_mm
    rmax = R - r
    h0 = homography(cam, 0.0)
    # direction from the dish centre to the nearest image edge (for "edge")
    c = imaged_circle_centre(h0, 0.0, 0.0, 1.0)[0]
    dists = [c[0], cam.width - 1 - c[0], c[1], cam.height - 1 - c[1]]
    edge_dir = [(-1, 0), (1, 0), (0, 1), (0, -1)][int(np.argmin(dists))]  # image v down = y up
    n_sph = n_white + 2
    pos = np.full((n, n_sph, 2), np.nan)
    black = np.zeros((n, n_sph), bool)
    black[:, 0] = True
    case = np.array([cases[k % len(cases)] for k in range(n)])
    dust = []
    for f in range(n):
        kind = case[f]
        placed = []
        extra_dust = np.zeros((0, 4))
        if kind != "missing":
            if kind in ("wall", "edge"):
                phi = (math.atan2(edge_dir[1], edge_dir[0]) + rng.uniform(-0.25, 0.25)
                       if kind == "edge" else rng.uniform(0, 2 * math.pi))
                rho = rmax - rng.uniform(0.0, 0.2)
            else:
                phi = rng.uniform(0, 2 * math.pi)
                rho = (rmax - 1.0) * math.sqrt(rng.uniform())
            pos[f, 0] = rho * math.cos(phi), rho * math.sin(phi)
            placed.append(pos[f, 0])
            if kind == "touching":
                for _ in range(int(rng.integers(2, 4))):
                    for _ in range(40):
                        a = rng.uniform(0, 2 * math.pi)
                        p = pos[f, 0] + (2 * r + rng.uniform(0, 0.05)) * np.array(
                            [math.cos(a), math.sin(a)])
                        if (np.hypot(*p) <= rmax
                                and all(np.hypot(*(p - q)) >= 2 * r for q in placed)):
                            placed.append(p)
                            break
            if kind == "dust":
                a = rng.uniform(0, 2 * math.pi)
                rim = pos[f, 0] + r * np.array([math.cos(a), math.sin(a)])
                u, v = imaged_circle_centre(h0, rim[0], rim[1], 1.0)[0]
                extra_dust = np.array([[u, v, rng.uniform(1.5, 2.5), rng.uniform(0.4, 0.6)]])
        if kind == "two":
            for _ in range(200):
                rr, a = rmax * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
                p = np.array([rr * math.cos(a), rr * math.sin(a)])
                if all(np.hypot(*(p - q)) >= 4 * r for q in placed):
                    placed.append(p)
                    black[f, len(placed) - 1] = True
                    break
        tries = 0
        while len(placed) < n_sph - (kind == "missing") and tries < 5000:
            tries += 1
            rr, a = rmax * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
            p = np.array([rr * math.cos(a), rr * math.sin(a)])
            if all(np.hypot(*(p - q)) >= 2 * r for q in placed):
                placed.append(p)
        start = 0 if kind != "missing" else 1
        pos[f, start:start + len(placed)] = placed
        dust.append(extra_dust)
    ang = rng.uniform(0, 2 * math.pi, (n, n_sph))
    vel_dir = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    return Scenes(pos, black, vel_dir, case, dust)


def _background(cam: LabCamera) -> np.ndarray:
    """(H, W) radiance of the empty dish, averaged over s x s samples per pixel."""
    s = 4
    hinv = np.linalg.inv(homography(cam, 0.0))
    off = (np.arange(s) + 0.5) / s - 0.5
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(float)
    acc = np.zeros((cam.height, cam.width))
    for dv in off:
        for du in off:
            x, y = _to_plane(hinv, u + du, v + dv)
            acc += _floor_radiance(cam, x, y)
    return acc / (s * s)


def _sphere_patch(cam, hinv_r, h_r, x0, y0, is_black, bg, s):
    """Draw one sphere (exact-outline supersampling, shading) into ``bg`` in place."""
    r = cam.sphere_radius_mm
    cu, cv = imaged_circle_centre(h_r, x0, y0, r)[0]
    half = r * cam.px_per_mm * 1.2 + 2
    i0, i1 = max(int(cu - half), 0), min(int(cu + half) + 1, cam.width - 1)
    j0, j1 = max(int(cv - half), 0), min(int(cv + half) + 1, cam.height - 1)
    if i1 < i0 or j1 < j0:
        return
    off = (np.arange(s) + 0.5) / s - 0.5
    vv, uu = np.mgrid[j0:j1 + 1, i0:i1 + 1].astype(float)
    u = np.broadcast_to(uu[..., None, None] + off[None, None, None, :],
                        vv.shape + (s, s)).reshape(vv.shape + (s * s,))
    v = np.broadcast_to(vv[..., None, None] + off[None, None, :, None],
                        vv.shape + (s, s)).reshape(vv.shape + (s * s,))
    x, y = _to_plane(hinv_r, u, v)
    dx, dy = (x - x0) / r, (y - y0) / r
    q = dx * dx + dy * dy
    inside = q < 1.0
    if not inside.any():
        return
    nz = np.sqrt(np.clip(1.0 - q, 0.0, None))
    L = cam.light
    hv = L + np.array([0, 0, 1.0])
    hv /= np.linalg.norm(hv)
    ndl = np.clip(dx * L[0] + dy * L[1] + nz * L[2], 0.0, None)
    ndh = np.clip(dx * hv[0] + dy * hv[1] + nz * hv[2], 0.0, None)
    if is_black:
        alb, ks, sh = cam.tracer_albedo, cam.tracer_specular, cam.tracer_shininess
    else:
        alb, ks, sh = cam.white_albedo, cam.white_specular, cam.white_shininess
    rad = alb * (cam.ambient + (1 - cam.ambient) * ndl) + ks * ndh ** sh
    cov = inside.mean(axis=-1)
    mean_in = np.where(inside, rad, 0.0).sum(axis=-1) / np.maximum(inside.sum(axis=-1), 1)
    patch = bg[j0:j1 + 1, i0:i1 + 1]
    patch[...] = cov * mean_in + (1 - cov) * patch


def _shadow(cam, h0inv, x0, y0, img):
    """Darken the floor where the sphere at (x0, y0) blocks the light (in place)."""
    r = cam.sphere_radius_mm
    L = cam.light
    el = math.radians(cam.light_elevation_deg)
    sx, sy = x0 - r / math.tan(el) * L[0] / math.hypot(L[0], L[1]), \
        y0 - r / math.tan(el) * L[1] / math.hypot(L[0], L[1])
    ax = np.array([L[0], L[1]]) / math.hypot(L[0], L[1])
    a_len, b_len = r / math.sin(el), r
    h0 = homography(cam, 0.0)
    cu, cv = imaged_circle_centre(h0, sx, sy, 1.0)[0]
    half = (a_len + cam.penumbra_mm) * cam.px_per_mm * 1.2 + 2
    i0, i1 = max(int(cu - half), 0), min(int(cu + half) + 1, cam.width - 1)
    j0, j1 = max(int(cv - half), 0), min(int(cv + half) + 1, cam.height - 1)
    if i1 < i0 or j1 < j0:
        return
    vv, uu = np.mgrid[j0:j1 + 1, i0:i1 + 1].astype(float)
    x, y = _to_plane(h0inv, uu, vv)
    px_, py_ = x - sx, y - sy
    along = px_ * ax[0] + py_ * ax[1]
    across = -px_ * ax[1] + py_ * ax[0]
    d = np.sqrt((along / a_len) ** 2 + (across / b_len) ** 2)  # 1 on the shadow's edge
    inside_dish = np.hypot(x, y) < cam.dish_radius_mm
    f = _smoothstep((1 - d) * r / cam.penumbra_mm + 0.5) * inside_dish
    img[j0:j1 + 1, i0:i1 + 1] *= 1 - cam.shadow_depth * f


def _vignetting(cam) -> np.ndarray:
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(float)
    cu, cv = (cam.width - 1) / 2, (cam.height - 1) / 2
    rho2 = ((u - cu) ** 2 + (v - cv) ** 2) / (cu * cu + cv * cv)
    return 1.0 - cam.vignetting * rho2


def _dust_gain(cam, specks: np.ndarray) -> np.ndarray:
    """Transmission of out-of-focus dust specks (u, v, sigma_px, depth) on the optics."""
    g = np.ones((cam.height, cam.width))
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(float)
    for cu, cv, sig, depth in specks:
        j0, j1 = max(int(cv - 4 * sig), 0), min(int(cv + 4 * sig) + 1, cam.height)
        i0, i1 = max(int(cu - 4 * sig), 0), min(int(cu + 4 * sig) + 1, cam.width)
        if j1 <= j0 or i1 <= i0:
            continue
        d2 = (u[j0:j1, i0:i1] - cu) ** 2 + (v[j0:j1, i0:i1] - cv) ** 2
        g[j0:j1, i0:i1] *= 1 - depth * np.exp(-d2 / (2 * sig * sig))
    return g


def _background_dust(cam, seed, n=30):
    """Small specks over the dish image (fixed on the optics)."""
    rng = np.random.default_rng([seed, 13])
    c = imaged_circle_centre(homography(cam, 0.0), 0.0, 0.0, 1.0)[0]
    R = cam.dish_radius_mm * cam.px_per_mm * 0.95
    rho, phi = R * np.sqrt(rng.uniform(size=n)), rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([c[0] + rho * np.cos(phi), c[1] + rho * np.sin(phi),
                            rng.uniform(0.5, 1.0, n), rng.uniform(0.4, 0.7, n)])


def render(scenes: Scenes, cam: LabCamera, seed: int = 0, dust_specks: int = 0):
    """Frames and truth for ``scenes`` seen by ``cam``.

    Returns
    -------
    frames : (T, H, W) uint8 (uint16 when cam.bit_depth > 8)
    truth_px : (T, 2) px, the tracer's imaged centre (NaN without a tracer)
    n_black : (T,) int, black spheres in view
    """
    from scipy import ndimage

    rng = np.random.default_rng([seed, 17])
    t, n_sph = scenes.pos_mm.shape[:2]
    h_r = homography(cam, cam.sphere_radius_mm)
    hinv_r = np.linalg.inv(h_r)
    h0inv = np.linalg.inv(homography(cam, 0.0))
    base = _background(cam)
    gain = _vignetting(cam) * cam.exposure_grey
    if dust_specks:
        gain = gain * _dust_gain(cam, _background_dust(cam, seed, dust_specks))
    k_sub = 1 if cam.blur_mm == 0 else max(int(math.ceil(cam.blur_mm * cam.px_per_mm / 0.5)), 2)
    frac = (np.arange(k_sub) + 0.5) / k_sub - 0.5
    # samples per px side: the tracer's outline is the truth, the faint white
    # spheres need few; with blur the sub-positions average out the rest
    s_black = cam.samples_per_px if k_sub == 1 else max(cam.samples_per_px // 2, 4)
    s_white = 4 if k_sub == 1 else 3
    top = 2 ** cam.bit_depth - 1
    frames = np.empty((t, cam.height, cam.width), np.uint8 if cam.bit_depth <= 8 else np.uint16)
    truth = np.full((t, 2), np.nan)
    n_black = np.zeros(t, np.int64)
    for f in range(t):
        acc = np.zeros_like(base)
        tr = []
        for k in range(k_sub):
            img = base.copy()
            p = scenes.pos_mm[f] + cam.blur_mm * frac[k] * scenes.vel_dir[f]
            ok = np.isfinite(p).all(axis=1)
            for i in np.nonzero(ok)[0]:
                _shadow(cam, h0inv, p[i, 0], p[i, 1], img)
            for i in np.nonzero(ok)[0]:
                _sphere_patch(cam, hinv_r, h_r, p[i, 0], p[i, 1], scenes.black[f, i], img,
                              s_black if scenes.black[f, i] else s_white)
            acc += img
            if ok[0] and scenes.black[f, 0]:
                tr.append(imaged_circle_centre(h_r, p[0, 0], p[0, 1], cam.sphere_radius_mm)[0])
        img = acc / k_sub * gain
        if len(scenes.dust[f]):
            img = img * _dust_gain(cam, scenes.dust[f])
        if cam.defocus_sigma_px > 0:
            img = ndimage.gaussian_filter(img, cam.defocus_sigma_px, mode="nearest")
        if cam.electrons_per_grey > 0:
            img = rng.poisson(np.clip(img, 0, None) * cam.electrons_per_grey) / cam.electrons_per_grey
        if cam.read_noise_grey > 0:
            img = img + rng.normal(0.0, cam.read_noise_grey, img.shape)
        scale = top / 255.0
        frames[f] = np.clip(np.rint(img * scale), 0, top)
        if tr:
            truth[f] = np.mean(tr, axis=0)
        n_black[f] = int((np.isfinite(scenes.pos_mm[f]).all(axis=1) & scenes.black[f]).sum())
    return frames, truth, n_black


# ---------------------------------------------------------------------------
# Setups, effects, codecs

SETUPS = {
    # 320 x 240 at 1.9 px/mm, the dish off-centre to the right
    "offcentre": LabCamera(),
    # 480 x 400 at 3.1 px/mm, the dish's wall 9 px from the top and bottom edges, tilted
    "large-tilted": LabCamera(width=480, height=400, px_per_mm=3.1, center_px=(251.2, 199.1),
                              tilt_deg=(6.0, -4.0), distance_mm=600.0),
    # 200 x 200 at 1.6 px/mm, the light from the other side, stronger vignetting
    "small": LabCamera(width=200, height=200, px_per_mm=1.6, center_px=(97.8, 101.4),
                       light_azimuth_deg=-60.0, light_elevation_deg=55.0, vignetting=0.35),
    # a harsh, low light: dark sphere rims, deep shadows (a stress case, not the paper's
    # diffuse light in which the white spheres are "practically invisible")
    "harsh": LabCamera(ambient=0.45, shadow_depth=0.3, light_elevation_deg=50.0),
    # held out: never looked at while the detectors and the calibration were tuned (its
    # numbers are reported apart). Another light (high, from the right), smaller spheres
    # (4 mm at 2.7 px/mm: 10.8 px radius), another tilt, a thinner wall, softer optics
    # (a slight defocus in every effect), deeper sphere shadows with a sharper penumbra.
    "heldout": LabCamera(width=332, height=324, px_per_mm=2.7, center_px=(166.4, 162.1),
                         tilt_deg=(-3.0, 5.0), distance_mm=800.0, sphere_radius_mm=4.0,
                         wall_thickness_mm=5.0, light_azimuth_deg=15.0,
                         light_elevation_deg=70.0, ambient=0.55, shadow_depth=0.18,
                         penumbra_mm=1.0, vignetting=0.3, defocus_sigma_px=0.6),
    # a second held-out setup, made after "heldout" had been looked at (and had steered one
    # choice): low light from the lower left (long shadows), 6 mm spheres at 1.7 px/mm,
    # another tilt, a thick wall, a soft penumbra, a slight defocus.
    "heldout2": LabCamera(width=360, height=300, px_per_mm=1.7, center_px=(190.4, 148.8),
                          tilt_deg=(2.0, 7.0), distance_mm=650.0, sphere_radius_mm=6.0,
                          wall_thickness_mm=9.0, light_azimuth_deg=-150.0,
                          light_elevation_deg=45.0, ambient=0.6, shadow_depth=0.15,
                          penumbra_mm=2.0, vignetting=0.2, defocus_sigma_px=0.4),
}
DEFAULT_SETUPS = ("offcentre", "large-tilted", "small")
HELDOUT_SETUPS = ("heldout", "heldout2")

EFFECTS = {
    "clean": {},
    "noise": dict(electrons_per_grey=12.0, read_noise_grey=1.5),
    "blur": dict(blur_mm=1.2, electrons_per_grey=12.0, read_noise_grey=1.5),
    "defocus": dict(defocus_sigma_px=1.0, electrons_per_grey=12.0, read_noise_grey=1.5),
    "mjpeg": dict(electrons_per_grey=12.0, read_noise_grey=1.5),
    "mp4v": dict(electrons_per_grey=12.0, read_noise_grey=1.5),
    "h264": dict(electrons_per_grey=12.0, read_noise_grey=1.5),
}
CODEC_OF_EFFECT = {"mjpeg": ("MJPG", ".avi"), "mp4v": ("mp4v", ".mp4"), "h264": ("avc1", ".mp4")}


def available_codecs(folder) -> dict:
    """{effect: bool}: which of the codec effects this OpenCV build can write."""
    import os

    from .io import open_video_writer

    out = {}
    for eff, (cc, ext) in CODEC_OF_EFFECT.items():
        p = os.path.join(str(folder), f"probe_{eff}{ext}")
        w = open_video_writer(p, cc, 50.0, (64, 64))
        out[eff] = w.isOpened()
        w.release()
        if os.path.exists(p):
            os.remove(p)
    return out


def encode(frames: np.ndarray, path, codec: str, fps: float = 50.0, quality: int = 90):
    """Write uint8 frames with ``codec`` (a fourcc) to ``path`` and read them back
    with ``vision.io.VideoReader`` (what ``replicate track`` does)."""
    import cv2

    from .io import VideoReader, open_video_writer

    h, w = frames.shape[1:]
    wr = open_video_writer(path, codec, fps, (w, h))
    if not wr.isOpened():
        raise ValueError(f"this OpenCV cannot write codec {codec!r} to {path}")
    if codec == "MJPG":
        wr.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
    for fr in frames:
        wr.write(cv2.cvtColor(fr, cv2.COLOR_GRAY2BGR))
    wr.release()
    return np.stack(list(VideoReader(path)))


@dataclasses.dataclass
class CorpusClip:
    """One (setup, effect) clip: frames as the tracker will see them, the truth."""

    setup: str
    effect: str
    camera: LabCamera
    frames: np.ndarray
    truth_px: np.ndarray
    n_black: np.ndarray
    case: np.ndarray


def corpus(n_frames: int = 28, setups=DEFAULT_SETUPS, effects=("clean", "noise", "blur"),
           cases=CASES, seed: int = 0, folder=None, dust_specks: int = 30) -> Iterator[CorpusClip]:
    """The corpus clip by clip: ``n_frames`` scenes per setup, each effect.

    Codec effects ("mjpeg", "mp4v", "h264") write a real file into ``folder``
    (required for them) and read it back; a codec this OpenCV cannot write
    is skipped. Frames of the "dust" case (and all frames when
    ``dust_specks``) carry optics dust.
    """
    import tempfile

    for s in setups:
        if s not in SETUPS:
            raise ValueError(f"setup {s!r} is not allowed: one of {sorted(SETUPS)}")
    for e in effects:
        if e not in EFFECTS:
            raise ValueError(f"effect {e!r} is not allowed: one of {sorted(EFFECTS)}")
    tmp = None
    if folder is None and any(e in CODEC_OF_EFFECT for e in effects):
        tmp = tempfile.TemporaryDirectory()
        folder = tmp.name
    try:
        can = available_codecs(folder) if folder is not None else {}
        for si, name in enumerate(setups):
            base = SETUPS[name]
            scenes = make_scenes(n_frames, base, cases, seed=seed + 101 * si)
            for effect in effects:
                if effect in CODEC_OF_EFFECT and not can.get(effect, False):
                    continue
                cam = base.with_(**EFFECTS[effect])
                frames, truth, nb = render(scenes, cam, seed=seed + 7 * si,
                                           dust_specks=dust_specks)
                if effect in CODEC_OF_EFFECT:
                    import os

                    cc, ext = CODEC_OF_EFFECT[effect]
                    frames = encode(frames, os.path.join(str(folder), f"{name}_{effect}{ext}"), cc)
                yield CorpusClip(name, effect, cam, frames, truth, nb, scenes.case)
    finally:
        if tmp is not None:
            tmp.cleanup()


def dish_ellipse(cam: LabCamera):
    """The dish's inner rim in the image, exactly: (cx, cy, a, b, angle) px, rad.

    The image of the circle r = R on the floor under H_0 (a conic); a is the
    semi-major axis, angle its direction from the image x axis (y down).
    """
    h = homography(cam, 0.0)
    hinv = np.linalg.inv(h)
    R = cam.dish_radius_mm
    c = np.diag([1.0, 1.0, -R * R])
    ci = hinv.T @ c @ hinv
    centre = np.linalg.solve(ci[:2, :2], -ci[:2, 2])
    # (p - c)^T A (p - c) = k with k = c^T A c - f
    a2 = ci[:2, :2]
    k = centre @ a2 @ centre - ci[2, 2]
    evals, evecs = np.linalg.eigh(a2 / k)
    axes = 1.0 / np.sqrt(evals)  # ascending evals: major axis first
    v = evecs[:, 0]
    angle = (math.atan2(v[1], v[0]) + math.pi / 2) % math.pi - math.pi / 2
    return float(centre[0]), float(centre[1]), float(axes[0]), float(axes[1]), angle


def true_calibration(cam: LabCamera):
    """The exact ``vision.Calibration`` of a LabCamera's dish rim."""
    from .calibrate import Calibration

    cx, cy, a, b, angle = dish_ellipse(cam)
    return Calibration(cx, cy, a / cam.dish_radius_mm, a, cam.sphere_radius_mm,
                       cam.dish_radius_mm, "corpus", axis_ratio=min(b / a, 1.0),
                       ellipse_angle_rad=angle if b / a < 1.0 else 0.0,
                       frame_shape=(cam.height, cam.width))

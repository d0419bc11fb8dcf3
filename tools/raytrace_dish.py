"""A third, blind way to film the dish: ray-cast frames, tracked as a user would track them.

Neither ``vision.camera`` (our pipeline's camera) nor ``vision.corpus`` (the
independent test corpus the detectors were checked on) is used here, and the
detectors were never tuned on these frames: it is a blind check of
``replicate track`` on video drawn by a third renderer.

What differs from both: every pixel is a ray cast from a pinhole camera
(perspective, tilted) into a 3D scene, on a 2 x 2 sub-pixel grid. The spheres
are real spheres (their silhouette, not the image of their equator), shaded
Lambert + Blinn-Phong under an *area* light (8 directions in a cone of
``light_spread_deg``), so every shadow has a physical penumbra: the shadows
the spheres cast on the floor and on each other, the wall's shadow on the
floor. The wall is a cylinder (its inner face and its top seen in
perspective). Vignetting, a Gaussian lens blur or a disc defocus, motion blur
over the exposure, Poisson and read noise, 8 bits, and MJPEG through
OpenCV's writer.

Truth: the centre of the image of the tracer's equator (the circle the
detectors fit; the silhouette's centre differs by < 0.005 px at this
distance), averaged over the exposure.

Run: ``python tools/raytrace_dish.py [--frames 40] [--seed 0] [--out DIR]``;
prints, per effect, RMS / worst / wall error of ``replicate track`` with each
detector. Lengths in mm, the dish frame (z up from the floor).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np


@dataclasses.dataclass(frozen=True)
class Rig:
    width: int = 384
    height: int = 320
    px_per_mm: float = 2.7          # on the floor at the dish centre
    distance_mm: float = 650.0      # camera height above the floor
    dish_centre_px: tuple = (187.3, 163.1)   # where the floor's centre lands (off-centre)
    camera_xy_mm: tuple = (3.0, -2.0)   # the dish is off-centre in the image
    tilt_deg: tuple = (1.2, -0.8)       # about the camera's x and y axes
    dish_radius_mm: float = 50.0
    wall_height_mm: float = 8.0
    wall_thickness_mm: float = 3.0
    sphere_radius_mm: float = 5.0
    light_azimuth_deg: float = 35.0
    light_elevation_deg: float = 55.0
    light_spread_deg: float = 4.0
    ambient: float = 0.3
    floor_albedo: float = 0.62
    wall_albedo: float = 0.10
    bench_albedo: float = 0.35
    white_albedo: float = 0.92
    tracer_albedo: float = 0.05
    vignetting: float = 0.22
    exposure: float = 235.0          # grey level of a fully lit white Lambert surface

    @property
    def focal_px(self) -> float:
        return self.px_per_mm * self.distance_mm

    def rotation(self) -> np.ndarray:
        ax, ay = np.radians(self.tilt_deg)
        rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
        ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
        return rx @ ry

    def centre(self) -> np.ndarray:
        return np.array([self.camera_xy_mm[0], self.camera_xy_mm[1], self.distance_mm])

    @property
    def principal_px(self) -> tuple:
        """The principal point that puts the floor's centre at ``dish_centre_px``."""
        q = -self.centre() @ self.rotation()
        return (self.dish_centre_px[0] - self.focal_px * q[0] / -q[2],
                self.dish_centre_px[1] + self.focal_px * q[1] / -q[2])

    def project(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) points (mm) -> (..., 2) pixels (x right, y down)."""
        q = (np.asarray(p, float) - self.centre()) @ self.rotation()   # camera frame: R^T (p - C)
        u0, v0 = self.principal_px
        u = u0 + self.focal_px * q[..., 0] / -q[..., 2]
        v = v0 - self.focal_px * q[..., 1] / -q[..., 2]
        return np.stack([u, v], axis=-1)

    def rays(self, ss: int) -> np.ndarray:
        """Unit ray directions (H*ss, W*ss, 3), dish frame, on an ss x ss sub-pixel grid."""
        off = (np.arange(ss) + 0.5) / ss - 0.5
        u = (np.arange(self.width)[:, None] + off[None, :]).ravel()
        v = (np.arange(self.height)[:, None] + off[None, :]).ravel()
        uu, vv = np.meshgrid(u, v)
        u0, v0 = self.principal_px
        d = np.stack([(uu - u0) / self.focal_px, -(vv - v0) / self.focal_px, -np.ones_like(uu)],
                     axis=-1)
        d = d @ self.rotation().T
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def light_dirs(self, k: int = 8) -> np.ndarray:
        az, el = math.radians(self.light_azimuth_deg), math.radians(self.light_elevation_deg)
        c = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        a = np.cross(c, [0.0, 0.0, 1.0])
        a /= np.linalg.norm(a)
        b = np.cross(c, a)
        s = math.radians(self.light_spread_deg)
        # a ring of k directions at 0.7 of the cone's radius (its area's mean radius)
        phi = 2 * np.pi * (np.arange(k) + 0.5) / k
        dirs = c[None, :] + 0.7 * s * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)
        return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


#: Two labs: the paper's homogeneous light (an annular lamp around the dish and a ring
#: lamp on top: shallow, wide shadows), and one lamp at 55 degrees (deep shadows).
RIGS = {
    "ring": Rig(ambient=0.8, light_elevation_deg=75.0, light_spread_deg=12.0),
    "lamp": Rig(),
}


def _sphere_hit(o, d, c, r):
    """Nearest t > 0 of rays o + t d (d unit) with a sphere, inf where none."""
    oc = o - c
    b = np.einsum("...k,...k->...", oc, d)
    disc = b * b - (np.einsum("...k,...k->...", oc, oc) - r * r)
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc > 0) & (t > 1e-6), t, np.inf)


def render(rig: Rig, centres: np.ndarray, tracer: int, ss: int = 2) -> np.ndarray:
    """Radiance image (H, W) in grey levels (float) of spheres at ``centres`` (N, 3) mm."""
    d = rig.rays(ss)
    o = rig.centre()
    r, big = rig.sphere_radius_mm, rig.dish_radius_mm
    shape = d.shape[:2]
    # the floor / wall / bench, then spheres in front of them
    t_floor = o[2] / -d[..., 2]
    p_floor = o + t_floor[..., None] * d
    t_top = (o[2] - rig.wall_height_mm) / -d[..., 2]
    rho_top = np.hypot(*(o[:2] + t_top[..., None] * d[..., :2]).transpose(2, 0, 1))
    rho_floor = np.hypot(p_floor[..., 0], p_floor[..., 1])
    kind = np.zeros(shape, np.int8)            # 0 floor, 1 inner wall, 2 wall top, 3 bench
    kind[(rho_top < big) & (rho_floor >= big)] = 1
    kind[(rho_top >= big) & (rho_top <= big + rig.wall_thickness_mm)] = 2
    kind[rho_top > big + rig.wall_thickness_mm] = 3
    t_hit = np.where(kind == 2, t_top, t_floor)
    # inner wall: where the ray leaves rho = R (outward) before the floor
    dx, dy = d[..., 0], d[..., 1]
    a2 = dx * dx + dy * dy
    b2 = o[0] * dx + o[1] * dy
    c2 = o[0] ** 2 + o[1] ** 2 - big * big
    t_wall = (-b2 + np.sqrt(np.maximum(b2 * b2 - a2 * c2, 0.0))) / np.maximum(a2, 1e-30)
    t_hit = np.where(kind == 1, t_wall, t_hit)
    normal = np.zeros(shape + (3,))
    normal[..., 2] = 1.0
    p_wall = o + t_wall[..., None] * d
    inward = -p_wall[..., :2] / big
    normal[kind == 1] = np.concatenate([inward, np.zeros(shape + (1,))], axis=-1)[kind == 1]
    sphere = np.full(shape, -1, np.int32)
    for i, c in enumerate(centres):
        px = rig.project(c)
        half = (r + 1.0) * rig.focal_px / (o[2] - c[2]) * ss + 2 * ss
        y0, y1 = int(max((px[1] + 0.5) * ss - half, 0)), int(min((px[1] + 0.5) * ss + half, shape[0]))
        x0, x1 = int(max((px[0] + 0.5) * ss - half, 0)), int(min((px[0] + 0.5) * ss + half, shape[1]))
        if y0 >= y1 or x0 >= x1:
            continue
        t = _sphere_hit(o, d[y0:y1, x0:x1], c, r)
        win = t < t_hit[y0:y1, x0:x1]
        t_hit[y0:y1, x0:x1] = np.where(win, t, t_hit[y0:y1, x0:x1])
        sphere[y0:y1, x0:x1][win] = i
    p = o + t_hit[..., None] * d
    on = sphere >= 0
    normal[on] = (p[on] - centres[sphere[on]]) / r
    albedo = np.choose(kind.astype(int), [rig.floor_albedo, rig.wall_albedo, rig.wall_albedo,
                                          rig.bench_albedo])
    albedo = np.where(on, np.where(sphere == tracer, rig.tracer_albedo, rig.white_albedo), albedo)
    lights = rig.light_dirs()
    lit = np.zeros(shape)
    spec = np.zeros(shape)
    view = -d
    shininess = np.where(sphere == tracer, 400.0, 30.0)
    k_spec = np.where(on, np.where(sphere == tracer, 0.9, 0.08), 0.0)
    receives = (kind == 0) | on       # the floor and the spheres receive cast shadows
    flat_p = p.reshape(-1, 3)
    flat_n = normal.reshape(-1, 3)
    flat_s = sphere.ravel()
    reach = r / math.tan(math.radians(max(rig.light_elevation_deg - 10, 5))) + 2 * r
    near = []                          # per sphere: the points its shadow can reach
    for i, c in enumerate(centres):
        idx = np.nonzero(receives.ravel() & (np.abs(flat_p[:, 0] - c[0]) < reach)
                         & (np.abs(flat_p[:, 1] - c[1]) < reach) & (flat_s != i))[0]
        near.append((idx, flat_p[idx] + 1e-4 * flat_n[idx]))
    ox, oy = p[..., 0], p[..., 1]
    for light in lights:
        cos = np.clip(normal @ light, 0.0, None)
        # the wall's shadow: the ray to the light leaves rho = R below the wall's top
        la2 = light[0] ** 2 + light[1] ** 2
        lb = ox * light[0] + oy * light[1]
        lc = ox * ox + oy * oy - big * big
        s_out = (-lb + np.sqrt(np.maximum(lb * lb - la2 * lc, 0.0))) / la2
        visible = ~(receives & (p[..., 2] + s_out * light[2] < rig.wall_height_mm))
        flat_v = visible.ravel()
        for (idx, start), c in zip(near, centres):
            if idx.size:
                t = _sphere_hit(start, np.broadcast_to(light, start.shape), c, r)
                flat_v[idx[np.isfinite(t)]] = False
        lit += cos * visible
        h = view + light
        h /= np.linalg.norm(h, axis=-1, keepdims=True)
        spec += visible * (cos > 0) * np.clip(np.einsum("...k,...k->...", normal, h), 0, None) ** shininess
    lit /= len(lights)
    spec /= len(lights)
    radiance = albedo * (rig.ambient + (1 - rig.ambient) * lit) + k_spec * spec
    img = rig.exposure * radiance
    img = img.reshape(rig.height, ss, rig.width, ss).mean(axis=(1, 3))
    yy, xx = np.mgrid[0:rig.height, 0:rig.width]
    rho = np.hypot(xx - rig.width / 2, yy - rig.height / 2) / math.hypot(rig.width / 2, rig.height / 2)
    return img * (1 - rig.vignetting * rho ** 2)


def equator_centre(rig: Rig, c: np.ndarray) -> np.ndarray:
    """Centre (px) of the image of the sphere's equator (an ellipse under perspective)."""
    phi = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    ring = np.stack([c[0] + rig.sphere_radius_mm * np.cos(phi),
                     c[1] + rig.sphere_radius_mm * np.sin(phi), np.full_like(phi, c[2])], axis=1)
    uv = rig.project(ring).astype(np.float64)
    # the centre of an ellipse is the mean of points equally spaced in its parameter; the
    # image of a circle's points equally spaced in angle is not, so fit the conic
    x, y = uv[:, 0] - uv[:, 0].mean(), uv[:, 1] - uv[:, 1].mean()
    design = np.stack([x * x, x * y, y * y, x, y], axis=1)
    a, b, c, d, e = np.linalg.lstsq(design, np.ones_like(x), rcond=None)[0]
    centre = np.linalg.solve([[2 * a, b], [b, 2 * c]], [-d, -e])
    return centre + uv.mean(axis=0)


def scenes(rig: Rig, n_frames: int, rng: np.random.Generator, n_white: int = 18):
    """Per frame: sphere centres (M sub-positions, N, 3), tracer index, case name."""
    r, big = rig.sphere_radius_mm, rig.dish_radius_mm
    cases = ("free", "wall", "touching", "wall", "free", "touching")
    out = []
    for k in range(n_frames):
        case = cases[k % len(cases)]
        ang = rng.uniform(0, 2 * np.pi)
        if case == "wall":
            rho = big - r - rng.uniform(0.0, 0.3)
        else:
            rho = rng.uniform(0, big - 2.5 * r)
        tracer = np.array([rho * math.cos(ang), rho * math.sin(ang), r])
        placed = [tracer]
        if case == "touching":
            for _ in range(int(rng.integers(1, 3))):
                for _try in range(50):
                    a = rng.uniform(0, 2 * np.pi)
                    q = tracer + 2 * r * 1.0005 * np.array([math.cos(a), math.sin(a), 0.0])
                    if (np.hypot(q[0], q[1]) < big - r
                            and all(np.linalg.norm(q - s) >= 2 * r for s in placed)):
                        placed.append(q)
                        break
        while len(placed) < n_white + 1:
            a, rr = rng.uniform(0, 2 * np.pi), big * math.sqrt(rng.uniform()) - r
            q = np.array([rr * math.cos(a), rr * math.sin(a), r])
            if np.hypot(q[0], q[1]) < big - r and all(np.linalg.norm(q - s) >= 2 * r for s in placed):
                placed.append(q)
        centres = np.array(placed)
        # the tracer moves along the wall or freely during the 6 ms exposure (3 sub-positions)
        speed = rng.uniform(20, 150)
        heading = ang + math.pi / 2 if case == "wall" else rng.uniform(0, 2 * np.pi)
        step = speed * 0.006 / 2 * np.array([math.cos(heading), math.sin(heading), 0.0])
        sub = np.repeat(centres[None], 3, axis=0)
        sub[:, 0] += (np.arange(3) - 1)[:, None] * step
        if case == "wall":   # keep it against the wall
            rho_sub = np.hypot(sub[:, 0, 0], sub[:, 0, 1])
            sub[:, 0, :2] *= np.minimum(1.0, (big - r) / rho_sub)[:, None]
        out.append((sub, 0, case))
    return out


def film(rig: Rig, shots, effect: str, rng: np.random.Generator, rendered: dict):
    """The frames (uint8) and the tracer's true centres (px) of ``shots`` under ``effect``;
    ``rendered`` holds each shot's sub-position images, rendered once for every effect."""
    frames, truth = [], []
    for k, (sub, tracer, _) in enumerate(shots):
        blur = effect in ("blur", "mjpeg")
        if k not in rendered:
            rendered[k] = [render(rig, s, tracer) for s in sub]
        images = rendered[k]
        img = np.mean(images, axis=0) if blur else images[1]
        if effect == "defocus":
            disc = np.zeros((7, 7), np.float32)
            cv2.circle(disc, (3, 3), 2, 1.0, -1, lineType=cv2.LINE_AA)
            img = cv2.filter2D(img.astype(np.float32), -1, disc / disc.sum())
        else:
            img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.6)
        if effect != "clean":
            electrons = 6.0
            img = rng.poisson(np.clip(img, 0, None) * electrons) / electrons + rng.normal(0, 1.2, img.shape)
        frames.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
        centres = [equator_centre(rig, s[tracer]) for s in (sub if blur else sub[1:2])]
        truth.append(np.mean(centres, axis=0))
    return frames, np.array(truth)


def track(path: Path, out: Path, detector: str) -> np.ndarray:
    subprocess.run([sys.executable, "-m", "replicate", "track", str(path), "--out", str(out),
                    "--detector", detector], check=True, capture_output=True)
    import pandas as pd

    df = pd.read_csv(out)
    return df[["x", "y"]].to_numpy(float)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=36)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--effects", nargs="*", default=["clean", "noise", "blur", "defocus", "mjpeg"])
    ap.add_argument("--detectors", nargs="*", default=["improved", "paper"])
    ap.add_argument("--rig", choices=sorted(RIGS), default="ring")
    args = ap.parse_args(argv)
    rig = RIGS[args.rig]
    out = args.out or Path(tempfile.mkdtemp(prefix="raytrace_"))
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    # the first shot, the frame the calibration is read from, has its tracer off the rim
    shots = scenes(rig, args.frames, rng)
    rendered: dict = {}
    cases = np.array([c for _, _, c in shots])
    rows = []
    for effect in args.effects:
        frames, truth = film(rig, shots, effect, np.random.default_rng(args.seed + 1), rendered)
        if effect == "mjpeg":
            path = out / f"{effect}.avi"
            w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 50, (rig.width, rig.height), False)
            for f in frames:
                w.write(f)
            w.release()
        else:
            path = out / effect
            path.mkdir(exist_ok=True)
            for k, f in enumerate(frames):
                cv2.imwrite(str(path / f"f{k:04d}.png"), f)
        for det in args.detectors:
            xy = track(path, out / f"{effect}_{det}.csv", det)
            err = np.hypot(*(xy - truth).T)
            found = np.isfinite(err)
            wall = (cases == "wall") & found
            rms = lambda e: float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan  # noqa: E731
            rows.append(dict(effect=effect, detector=det, found=int(found.sum()), frames=len(err),
                             rms=rms(err[found]), worst=float(np.max(err[found], initial=0)),
                             wall_rms=rms(err[wall]),
                             bias_x=float(np.mean((xy - truth)[found, 0])),
                             bias_y=float(np.mean((xy - truth)[found, 1]))))
            r = rows[-1]
            print(f"{effect:8s} {det:9s} found {r['found']}/{r['frames']}  RMS {r['rms']:.3f}  worst "
                  f"{r['worst']:.3f}  wall {r['wall_rms']:.3f}  bias ({r['bias_x']:+.3f}, "
                  f"{r['bias_y']:+.3f}) px", flush=True)
    (out / "summary.json").write_text(json.dumps(rows, indent=1))
    print(f"frames and tracks in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

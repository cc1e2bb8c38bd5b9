"""Procedural surface textures: seeded, tileable numpy/OpenCV images, cached as PNG.

Every kind of surface (asphalt, paving slabs, brick, grass, …) is drawn from a seed as two
images of ``SIZE_PX``² pixels that repeat without seams:

* the albedo (sRGB), tinted by the object's colour, what Workbench's texture mode, Cycles and
  EEVEE all show;
* a surface map (linear): red = roughness, green = height (for a bump node).

One image covers ``KINDS[kind].tile_m`` metres (times the object's ``texture_scale_m``), so
the renderer maps it with UVs in metres divided by that (``uv_tile_m``). Images are made
at first use and cached under ``assets/textures/`` (``texture_files``); the same seed gives
the same pixels on every machine (numpy's PCG64 and OpenCV, no downloads).

Seamless by construction: noise is synthesised in the Fourier domain (periodic), blurs wrap
around the edges, cellular noise measures distances on the torus, and every grid pattern
(bricks, slabs, tiles, window bays) has a whole number of cells per image.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

SIZE_PX = 256
CACHE_DIR = Path(__file__).resolve().parents[1] / "assets" / "textures"


@dataclass(frozen=True)
class TextureMaps:
    albedo_rgb: np.ndarray  # uint8 H×W×3, sRGB
    roughness: np.ndarray  # uint8 H×W, roughness·255
    height: np.ndarray  # uint8 H×W, relative height (0 low, 255 high)


# --- tileable building blocks -------------------------------------------------------------


def fbm(rng: np.random.Generator, size: int = SIZE_PX, beta: float = 2.0, low_cut: float = 1.0,
        stretch: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """Periodic fractal noise (zero mean, unit std): white noise shaped by 1/f^(beta/2) in
    amplitude. ``stretch`` > 1 along an axis makes features longer along it (wood grain)."""
    white = rng.standard_normal((size, size))
    fy = np.fft.fftfreq(size)[:, None] * size * stretch[1]
    fx = np.fft.fftfreq(size)[None, :] * size * stretch[0]
    f = np.sqrt(fx**2 + fy**2)
    amp = np.where(f >= low_cut, 1.0 / np.maximum(f, 1e-9) ** (beta / 2.0), 0.0)
    out = np.real(np.fft.ifft2(np.fft.fft2(white) * amp))
    return (out - out.mean()) / max(out.std(), 1e-9)


def blur_wrap(img: np.ndarray, sigma_px: float) -> np.ndarray:
    pad = int(3 * sigma_px) + 1
    padded = np.pad(img, [(pad, pad), (pad, pad)] + [(0, 0)] * (img.ndim - 2), mode="wrap")
    return cv2.GaussianBlur(padded.astype(np.float32), (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)[pad:-pad, pad:-pad]


def worley(rng: np.random.Generator, points: int, size: int = SIZE_PX) -> tuple[np.ndarray, np.ndarray]:
    """Cellular noise on the torus: distance to the nearest seed point (in pixels) and the
    index of that point, per pixel (OpenCV's exact distance transform on a 3×3 tiling)."""
    seeds = rng.integers(0, size, (points, 2))
    free = np.ones((size, size), np.uint8)
    free[seeds[:, 1], seeds[:, 0]] = 0
    tiled = np.tile(free, (3, 3))
    dist, labels = cv2.distanceTransformWithLabels(tiled, cv2.DIST_L2, cv2.DIST_MASK_PRECISE, labelType=cv2.DIST_LABEL_PIXEL)
    # Labels number the zero pixels in scan order; map each back to its seed point.
    ys, xs = np.nonzero(tiled == 0)
    owner = np.zeros(len(ys) + 1, np.int64)
    index = {(int(x) % size, int(y) % size): i for i, (x, y) in enumerate(seeds)}
    owner[1:] = [index[(int(x) % size, int(y) % size)] for x, y in zip(xs, ys)]
    return dist[size:2 * size, size:2 * size], owner[labels[size:2 * size, size:2 * size]]


def grid_cells(rows: int, cols: int, stagger: bool = False, size: int = SIZE_PX) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A grid of ``rows``×``cols`` cells over the image (half-cell offset on odd rows when
    staggered): each pixel's cell id, and its distances in pixels to the cell's horizontal
    and vertical edges."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5  # pixel centres
    ch, cw = size / rows, size / cols
    r = np.floor(y / ch).astype(int)
    xs = (x + (r % 2) * cw / 2) % size if stagger else x
    c = np.floor(xs / cw).astype(int) % cols
    fy, fx = y - r * ch, xs - np.floor(xs / cw) * cw
    return r * cols + c, np.minimum(fy, ch - fy), np.minimum(fx, cw - fx)


def _per_cell(rng: np.random.Generator, cell: np.ndarray, spread: float) -> np.ndarray:
    return (1.0 + spread * rng.standard_normal(cell.max() + 1))[cell]


def _tint(tint: np.ndarray, *factors: np.ndarray) -> np.ndarray:
    f = np.prod(np.broadcast_arrays(*factors), axis=0)
    return tint[None, None, :] * (f[..., None] if f.ndim == 2 else f)


def _mix(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> np.ndarray:
    m = mask[..., None] if a.ndim == 3 and mask.ndim == 2 else mask
    return a * (1 - m) + b * m


def _smooth_step(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3 - 2 * t)


# --- the kinds ----------------------------------------------------------------------------
# Each generator: (rng, tint as sRGB floats 0..1) → (albedo sRGB float H×W×3, roughness, height), floats 0..1.


ASPHALT_SIZE_PX = 768  # 12 m at 1.6 cm a pixel, as the others: a 4 m tile's patches read as a checkerboard


def _asphalt(rng, tint):
    n = ASPHALT_SIZE_PX
    grain = fbm(rng, n, beta=0.3)
    mid = fbm(rng, n, beta=2.2)
    coarse = fbm(rng, n, beta=3.0)
    stones = rng.random((n, n)) > 0.985
    lum = 1.0 + 0.10 * grain + 0.07 * mid + 0.25 * stones
    # A few patches of newer (darker) asphalt, 1–4 m, irregular edges, wrapping round the tile.
    patch = np.zeros((n, n), np.float32)
    for _ in range(int(rng.integers(1, 4))):
        h, w = rng.integers(n // 12, n // 3, 2)
        y0, x0 = rng.integers(0, n, 2)
        patch[np.ix_((y0 + np.arange(h)) % n, (x0 + np.arange(w)) % n)] = 1.0
    patch = blur_wrap(patch, 1.0) * (0.75 + 0.25 * _smooth_step(fbm(rng, n, beta=2.0), -1.0, 1.0))
    lum = lum * (1 - 0.2 * patch)
    # Wear: paler, polished areas; cracks where ridged noise is thin.
    wear = _smooth_step(coarse, 0.4, 1.6)
    ridge = np.abs(fbm(rng, n, beta=2.6))
    crack = (1 - _smooth_step(ridge, 0.0, 0.05)) * (1 - patch)
    lum = lum * (1 + 0.18 * wear) * (1 - 0.55 * crack)
    albedo = _tint(tint, lum)
    rough = 0.85 - 0.15 * wear + 0.04 * grain
    height = 0.5 + 0.12 * grain + 0.3 * stones - 0.4 * crack
    return albedo, rough, height


def _paving(rng, tint, rows=4, joint_px=2.0):
    cell, ey, ex = grid_cells(rows, rows, stagger=True)
    edge = np.minimum(ey, ex)
    joint = 1 - _smooth_step(edge, joint_px * 0.5, joint_px * 1.5)
    slab = _per_cell(rng, cell, 0.06)
    stain = _smooth_step(fbm(rng, beta=2.8), 0.8, 2.0)
    lum = slab * (1 + 0.05 * fbm(rng, beta=0.6)) * (1 - 0.18 * stain)
    albedo = _mix(_tint(tint, lum), _tint(tint * 0.55, np.ones_like(lum)), joint)
    rough = 0.8 + 0.1 * joint
    height = 0.7 * (1 - joint) + 0.05 * fbm(rng, beta=1.0)
    return albedo, rough, height


def _kerb(rng, tint):
    _, _, ex = grid_cells(1, 1)  # one kerb stone per tile (1 m), the joint at the tile edge
    joint = 1 - _smooth_step(ex, 1.0, 2.5)
    lum = 1 + 0.06 * fbm(rng, beta=1.2) + 0.05 * fbm(rng, beta=0.3)
    albedo = _tint(tint, lum * (1 - 0.45 * joint))
    return albedo, 0.8 + 0.05 * joint, 0.6 * (1 - joint) + 0.05 * fbm(rng, beta=0.5)


def _brick(rng, tint):
    # 8 bricks across and 32 courses per tile: 0.225 × 0.075 m pitch on a 1.8 × 2.4 m tile.
    cell, ey, ex = grid_cells(32, 8, stagger=True)
    mortar = 1 - _smooth_step(np.minimum(ey, ex), 0.5, 1.2)
    brick = _per_cell(rng, cell, 0.10)
    hue = rng.normal(0.0, 0.04, (cell.max() + 1, 3))[cell]
    lum = brick * (1 + 0.06 * fbm(rng, beta=0.4))
    albedo_brick = _tint(tint, lum) * (1 + hue)
    albedo_mortar = _tint(np.array([0.72, 0.70, 0.66]), 1 + 0.05 * fbm(rng, beta=0.5))
    albedo = _mix(albedo_brick, albedo_mortar, mortar)
    return albedo, 0.85 + 0.1 * mortar, 0.75 * (1 - mortar) + 0.06 * fbm(rng, beta=0.6)


def _concrete(rng, tint):
    # Formwork panels: 2 × 4 per tile (1.2 × 0.6 m on a 2.4 m tile) with tie holes.
    _, ey, ex = grid_cells(4, 2)
    joint = 1 - _smooth_step(np.minimum(ey, ex), 0.5, 1.5)
    pores = blur_wrap((rng.random((SIZE_PX, SIZE_PX)) > 0.996).astype(np.float32), 0.7) * 4
    cloud = fbm(rng, beta=2.4)
    lum = (1 + 0.07 * cloud + 0.04 * fbm(rng, beta=0.4)) * (1 - 0.25 * joint) * (1 - 0.35 * np.clip(pores, 0, 1))
    streaks = _smooth_step(fbm(rng, beta=2.0, stretch=(0.15, 3.0)), 0.8, 2.2)
    albedo = _tint(tint, lum * (1 - 0.12 * streaks))
    return albedo, 0.9 - 0.05 * cloud.clip(-1, 1), 0.55 - 0.3 * joint - 0.3 * np.clip(pores, 0, 1) + 0.04 * cloud


NIGHT_FACADE_BAYS = 8  # bays across and storeys up in one image of the night facade
NIGHT_FACADE_SIZE_PX = 512


def _night_facade(rng, tint):
    # A curtain wall after dark, 8 bays × 8 storeys per image so that which windows are lit
    # does not repeat bay by bay: dark glass and frames, spandrels of the facade's colour in
    # the dark, about a quarter of the panes lit — whole storeys busier than others — by warm
    # lamps or cool office light, some behind half-drawn blinds.
    n, size = NIGHT_FACADE_BAYS, NIGHT_FACADE_SIZE_PX
    bay = size // n
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    fy, fx = (y % bay) / bay, (x % bay) / bay  # where in its bay a pixel lies
    frame = 3.0 / bay
    mull = (fx < frame / 2) | (fx > 1 - frame / 2) | (np.abs(fx - 0.5) < frame / 2)
    spandrel = fy > 0.72
    transom = (np.abs(fy - 0.72) < frame / 2) | (fy < frame / 2) | (fy > 1 - frame / 2)
    frames = (mull | transom).astype(np.float64)
    pane_col = (x // (bay / 2)).astype(int)  # two panes per bay
    storey = (y // bay).astype(int)
    busy = rng.uniform(0.05, 0.55, n)  # each storey's share of lit panes
    lit = rng.random((n, 2 * n)) < busy[:, None]
    light = np.where((rng.random((n, 2 * n)) < 0.6)[..., None], [1.0, 0.8, 0.52], [0.82, 0.9, 1.0]) * rng.uniform(0.5, 0.95, (n, 2 * n))[..., None]
    blind = rng.uniform(0.0, 0.6, (n, 2 * n)) * (rng.random((n, 2 * n)) < 0.35)
    on = lit[storey, pane_col]
    shade = np.where(fy < blind[storey, pane_col], 0.35, 1.0) * (0.85 + 0.15 * fy)  # brighter low down, as a lit room's floor is
    dark_glass = 0.03 + 0.01 * fbm(rng, size, beta=3.0, low_cut=2.0)
    pane = np.where(on[..., None], light[storey, pane_col] * shade[..., None], dark_glass[..., None] * np.array([0.8, 0.9, 1.0]))
    panel = _tint(tint, np.full((size, size), 0.09))
    albedo = np.where(spandrel[..., None], panel, pane)
    albedo = _mix(albedo, np.broadcast_to(np.array([0.04, 0.04, 0.045]), albedo.shape), frames)
    rough = np.where(spandrel, 0.7, 0.05) * (1 - frames) + 0.35 * frames
    height = 0.4 + 0.4 * frames + 0.1 * spandrel
    return albedo, rough, height


def _glass_facade(rng, tint):
    # One bay of a curtain wall: 3.0 m wide, one 3.2 m storey; a spandrel panel, two panes.
    y, x = np.mgrid[0:SIZE_PX, 0:SIZE_PX].astype(np.float64)
    frame = 6.0
    mull = (x < frame / 2) | (x > SIZE_PX - frame / 2) | (np.abs(x - SIZE_PX / 2) < frame / 2)
    spandrel = y > SIZE_PX * (1 - 0.28)  # image rows go down: the bottom of the storey
    transom = (np.abs(y - SIZE_PX * 0.72) < frame / 2) | (y < frame / 2) | (y > SIZE_PX - frame / 2)
    frames = (mull | transom).astype(np.float64)
    # Panes: a sky reflection gradient (paler up high) and a faint blind/interior behind.
    sky = np.array([0.55, 0.66, 0.78])
    interior = np.array([0.18, 0.2, 0.22])
    v = y / SIZE_PX
    pane = (0.45 + 0.35 * (1 - v))[..., None] * sky + 0.35 * interior + 0.04 * fbm(rng, beta=3.0, low_cut=2.0)[..., None]
    blinds = (rng.random() < 0.5) * ((y % 8) < 2) * (v < 0.35)
    pane = pane * (1 - 0.25 * blinds[..., None])
    panel = _tint(tint, 1 + 0.04 * fbm(rng, beta=1.0))
    metal = np.broadcast_to(np.array([0.32, 0.33, 0.35]), pane.shape)
    albedo = np.where(spandrel[..., None], panel, pane)
    albedo = _mix(albedo, metal, frames)
    rough = np.where(spandrel, 0.7, 0.05)
    rough = rough * (1 - frames) + 0.35 * frames
    height = 0.4 + 0.4 * frames + 0.1 * spandrel
    return albedo, rough, height


def _grass(rng, tint):
    blades = fbm(rng, beta=0.2)
    clumps = fbm(rng, beta=2.0)
    dry = _smooth_step(fbm(rng, beta=3.0), 0.7, 1.8)
    dirt = _smooth_step(fbm(rng, beta=2.6), 1.4, 2.4)
    lum = 1 + 0.16 * blades + 0.12 * clumps
    green = _tint(tint, lum)
    straw = _tint(np.array([0.62, 0.58, 0.36]), lum)
    soil = _tint(np.array([0.36, 0.29, 0.21]), 1 + 0.1 * blades)
    albedo = _mix(_mix(green, straw, 0.5 * dry), soil, 0.8 * dirt)
    return albedo, 0.92 + 0.04 * blades, 0.5 + 0.2 * blades + 0.1 * clumps - 0.2 * dirt


def _bark(rng, tint):
    ridges = fbm(rng, beta=2.2, stretch=(0.25, 4.0))
    furrow = 1 - _smooth_step(np.abs(ridges), 0.0, 0.35)
    fine = fbm(rng, beta=0.5)
    lum = (1 + 0.1 * fine) * (1 - 0.5 * furrow) * (1 + 0.1 * ridges)
    return _tint(tint, lum), 0.95 + 0.0 * fine, 0.7 - 0.6 * furrow + 0.05 * fine


def _foliage(rng, tint):
    dist, idx = worley(rng, 110)
    leaf = 1 - _smooth_step(dist, 6.0, 13.0)
    shade = (0.75 + 0.45 * rng.random(idx.max() + 1))[idx]
    hue = rng.normal(0.0, 0.05, (idx.max() + 1, 3))[idx]
    lum = 0.5 + 0.6 * leaf * shade + 0.05 * fbm(rng, beta=0.5)
    return _tint(tint, lum) * (1 + hue), 0.75 - 0.2 * leaf, 0.2 + 0.7 * leaf


def _floor_tiles(rng, tint):
    cell, ey, ex = grid_cells(2, 2)  # 0.6 m tiles on a 1.2 m tile
    grout = 1 - _smooth_step(np.minimum(ey, ex), 0.8, 1.8)
    tile = _per_cell(rng, cell, 0.03)
    veins = _smooth_step(1 - np.abs(fbm(rng, beta=2.4)), 0.93, 1.0)
    speck = fbm(rng, beta=0.2)
    lum = tile * (1 + 0.03 * speck) * (1 - 0.12 * veins)
    albedo = _mix(_tint(tint, lum), _tint(tint * 0.6, np.ones_like(lum)), grout)
    return albedo, 0.2 + 0.5 * grout + 0.03 * speck, 0.7 * (1 - grout)


def _plaster(rng, tint):
    cloud = fbm(rng, beta=2.6)
    grain = fbm(rng, beta=0.3)
    lum = 1 + 0.025 * cloud + 0.025 * grain
    return _tint(tint, lum), 0.85 + 0.03 * grain, 0.5 + 0.15 * grain + 0.05 * cloud


CEILING_SIZE_PX = 512  # 2.4 m: 4 × 4 tiles, so a tile's tone or stain repeats only every 2.4 m


def _ceiling_tiles(rng, tint):
    """A suspended ceiling: 0.6 m mineral-fibre tiles laid in a white T-bar grid, the tiles
    fissured (short dark pits) and a touch different in tone, now and then one stained."""
    n = CEILING_SIZE_PX
    cell, ey, ex = grid_cells(4, 4, size=n)  # 213 px/m
    edge = np.minimum(ey, ex)
    bar = 1 - _smooth_step(edge, 2.0, 3.2)  # the T-bar's 24 mm face, 12 mm on each tile's side
    shade = _smooth_step(edge, 2.5, 3.5) * (1 - _smooth_step(edge, 3.5, 6.0))  # the tile's bevel in the bar's shadow
    pits = _smooth_step(-fbm(rng, n, beta=0.4), 1.9, 2.6) * (0.6 + 0.4 * _smooth_step(fbm(rng, n, beta=1.5, stretch=(3.0, 1.0)), -0.3, 0.8))
    tone = _per_cell(rng, cell, 0.02)
    stained = (rng.random(cell.max() + 1) < 0.1)[cell]  # a leak's brownish cloud on about one tile in ten
    stain = stained * _smooth_step(fbm(rng, n, beta=3.2), 0.3, 1.5)
    lum = tone * (1 - 0.22 * pits) * (1 - 0.08 * shade) * (1 - 0.06 * stain)
    tile = _tint(tint, lum) * (1 - stain[..., None] * np.array([0.0, 0.05, 0.12]))
    bar_rgb = _tint(np.minimum(tint * 1.06, 1.0), np.ones_like(lum))
    return _mix(tile, bar_rgb, bar), 0.9 - 0.5 * bar, 0.55 - 0.3 * pits + 0.4 * bar - 0.2 * shade


# The view through a high window of the hall: one panorama, periodic across, each pane a
# part of it from a seeded offset (scenes/hall.py), so neighbouring panes do not repeat.
WINDOW_VIEW_SIZE_PX = 512
WINDOW_VIEW_HORIZON = 0.78  # image height (from the top) of the far ground, seen from 3.4–5.4 m up


def _window_view(rng, tint):
    """Sky with clouds over the roofs and tree tops across the street, as a camera inside a
    lit hall sees them through glass: bright, a little hazy, with the glass' faint dust."""
    n = WINDOW_VIEW_SIZE_PX
    y, x = np.mgrid[0:n, 0:n].astype(np.float64) / n  # y down from the top, x along the panorama
    zenith, horizon = np.array([0.42, 0.58, 0.84]), np.array([0.80, 0.86, 0.92])
    sky = _mix(np.broadcast_to(zenith, (n, n, 3)), np.broadcast_to(horizon, (n, n, 3)), np.clip(y / WINDOW_VIEW_HORIZON, 0, 1) ** 1.5)
    cloud = _smooth_step(fbm(rng, n, beta=4.0, stretch=(0.5, 1.0)) + 0.25 * fbm(rng, n, beta=3.0), 0.2, 1.6)
    cloud *= 1 - _smooth_step(y, 0.45, 0.7)  # thinner towards the horizon
    sky = _mix(sky, np.broadcast_to(np.array([0.96, 0.96, 0.97]), sky.shape), 0.8 * cloud)
    # Roofs across the street: blocks of seeded width and height, a few lit-less windows each.
    block = np.zeros(n, np.int64)
    edges = np.cumsum(rng.integers(40, 110, size=40))
    edges = edges[edges < n]
    for k, e in enumerate(edges):
        block[e:] = k + 1
    block[block == block.max()] = 0  # the last block runs on into the first: periodic across
    top = (WINDOW_VIEW_HORIZON - rng.uniform(0.08, 0.3, size=block.max() + 1))[block]  # roof line, per block
    tone = rng.uniform(0.45, 0.75, size=block.max() + 1)[block]
    hue = np.array([[0.95, 0.9, 0.85], [0.85, 0.85, 0.88], [0.9, 0.75, 0.65]])[rng.integers(0, 3, size=block.max() + 1)][block]
    xs = np.arange(n)
    roof = y >= top[xs][None, :]
    wall = tone[xs][None, :, None] * hue[xs][None, :, :]
    win = ((y * n * 0.09) % 1.0 < 0.45) & ((x * 36) % 1.0 < 0.5) & (y > top[xs][None, :] + 0.03)
    wall = np.where(win[..., None], wall * 0.55 + 0.12 * sky, wall)
    view = np.where(roof[..., None], wall, sky)
    # The far pavement under the roofs, then street trees: round crowns of seeded size, with gaps.
    view = np.where((y > WINDOW_VIEW_HORIZON)[..., None], np.array([0.42, 0.42, 0.41]), view)
    px, py = np.meshgrid(xs, np.arange(n))
    lump = fbm(rng, n, beta=2.6)
    leaves, trunks = np.zeros((n, n), bool), np.zeros((n, n), bool)
    c = float(rng.uniform(0, 60))
    while c < n:
        r = rng.uniform(26, 50)
        cy = (WINDOW_VIEW_HORIZON + rng.uniform(-0.02, 0.04)) * n - 0.5 * r
        for shift in (-n, 0, n):  # periodic across the panorama
            dx = px - c - shift
            leaves |= np.hypot(dx, 1.15 * (py - cy)) < r * (1 + 0.12 * lump)
            trunks |= (np.abs(dx) < 0.09 * r) & (py > cy)
        c += rng.uniform(1.6, 3.0) * r
    shade = (0.75 + 0.25 * np.clip(fbm(rng, n, beta=2.2), -2, 2)) * (1.0 - 0.35 * _smooth_step(lump, -1.0, 1.5))
    view = np.where(trunks[..., None], np.array([0.2, 0.16, 0.12]), view)
    view = np.where(leaves[..., None], np.array([0.22, 0.35, 0.15]) * shade[..., None], view)
    # Through the glass: the view a touch hazy and greyed, dust in a faint blotch.
    view = 0.9 * view + 0.1 * np.array([0.75, 0.77, 0.8])
    view = view * (1 - 0.04 * _smooth_step(fbm(rng, n, beta=2.4), 0.5, 2.0))[..., None]
    albedo = np.clip(view * (tint / max(float(tint.max()), 1e-6)) ** 0.15, 0, 1)  # a tinted glass only a little tinted
    return albedo, np.full((n, n), 0.05), np.full((n, n), 0.5)


# What a shop window shows: SHOP_VARIANTS interiors side by side in one image, each a
# 1/SHOP_VARIANTS wide column, square per 2.4 m bay; a window's quad maps one (scenes/city.py).
SHOP_INTERIOR_SIZE_PX = 1024
SHOP_VARIANTS = 4  # shelves, clothes, a café, an office


def _shop_interior(rng, tint):
    """Four shop interiors seen through glass, tinted by the window's colour (the glass' grey
    blue by day, a lit interior's warm white at night, when the window glows in these colours):
    a back wall, the floor, ceiling lights, and shelves of goods, a rail of clothes with a
    mannequin, café tables under pendant lamps, or desks and a poster."""
    n, w = SHOP_INTERIOR_SIZE_PX, SHOP_INTERIOR_SIZE_PX // SHOP_VARIANTS
    h = w  # the glass is square in the image, 2.4 × 2.3 m on the street
    img = np.zeros((n, n, 3), np.float64)
    tops = (n - h) // 2
    wall_rgb = [(0.85, 0.82, 0.75), (0.9, 0.88, 0.86), (0.75, 0.62, 0.48), (0.82, 0.84, 0.86)]
    for k in range(SHOP_VARIANTS):
        x0 = k * w
        cell = np.ones((h, w, 3)) * np.array(wall_rgb[k])
        floor_y = int(0.86 * h)
        cell[floor_y:] = (0.45, 0.42, 0.4) if k != 2 else (0.4, 0.3, 0.22)
        cell[: int(0.06 * h)] = (0.7, 0.7, 0.7)  # the ceiling's edge
        for cx in np.linspace(0.15, 0.85, 4) * w:  # ceiling lights
            cv2.rectangle(cell, (int(cx - 0.06 * w), int(0.02 * h)), (int(cx + 0.06 * w), int(0.045 * h)), (1.0, 1.0, 0.97), -1)
        if k == 0:  # shelves of goods
            for row in range(5):
                y = int((0.2 + 0.13 * row) * h)
                cv2.rectangle(cell, (int(0.04 * w), y), (int(0.96 * w), y + 4), (0.35, 0.33, 0.3), -1)
                x = int(0.05 * w)
                while x < 0.94 * w:
                    bw, bh = int(rng.integers(6, 16)), int(rng.integers(12, 28))
                    colour = tuple(float(c) for c in rng.uniform(0.15, 0.95, 3))
                    cv2.rectangle(cell, (x, y - bh), (x + bw, y - 1), colour, -1)
                    x += bw + int(rng.integers(1, 4))
            cv2.rectangle(cell, (int(0.55 * w), int(0.66 * h)), (int(0.95 * w), floor_y), (0.3, 0.3, 0.33), -1)  # a counter
        elif k == 1:  # a rail of clothes and a mannequin
            cv2.line(cell, (int(0.05 * w), int(0.3 * h)), (int(0.7 * w), int(0.3 * h)), (0.3, 0.3, 0.3), 3)
            x = int(0.06 * w)
            while x < 0.68 * w:
                gw = int(rng.integers(8, 14))
                colour = tuple(float(c) for c in rng.uniform(0.1, 0.9, 3))
                cv2.rectangle(cell, (x, int(0.31 * h)), (x + gw, int((0.55 + 0.15 * rng.random()) * h)), colour, -1)
                x += gw + 2
            mx = int(0.82 * w)
            cv2.circle(cell, (mx, int(0.3 * h)), int(0.035 * w), (0.92, 0.9, 0.88), -1)
            cv2.rectangle(cell, (mx - int(0.06 * w), int(0.34 * h)), (mx + int(0.06 * w), int(0.6 * h)), tuple(float(c) for c in rng.uniform(0.1, 0.8, 3)), -1)
            cv2.rectangle(cell, (mx - int(0.045 * w), int(0.6 * h)), (mx + int(0.045 * w), int(0.84 * h)), (0.15, 0.17, 0.25), -1)
        elif k == 2:  # a café: a counter at the back, tables and chairs, pendant lamps
            cv2.rectangle(cell, (int(0.05 * w), int(0.5 * h)), (int(0.6 * w), int(0.72 * h)), (0.3, 0.2, 0.14), -1)
            cv2.rectangle(cell, (int(0.62 * w), int(0.15 * h)), (int(0.92 * w), int(0.38 * h)), (0.12, 0.12, 0.12), -1)  # a menu board
            for r_ in range(5):
                cv2.line(cell, (int(0.65 * w), int((0.19 + 0.035 * r_) * h)), (int((0.75 + 0.12 * rng.random()) * w), int((0.19 + 0.035 * r_) * h)), (0.9, 0.9, 0.85), 1)
            for tx in (0.2, 0.5, 0.8):
                cx = int(tx * w)
                cv2.line(cell, (cx, int(0.06 * h)), (cx, int(0.3 * h)), (0.2, 0.2, 0.2), 1)
                cv2.circle(cell, (cx, int(0.31 * h)), int(0.035 * w), (1.0, 0.93, 0.75), -1)
                cv2.rectangle(cell, (cx - int(0.09 * w), int(0.74 * h)), (cx + int(0.09 * w), int(0.76 * h)), (0.5, 0.36, 0.24), -1)
                cv2.rectangle(cell, (cx - 2, int(0.76 * h)), (cx + 2, floor_y), (0.2, 0.2, 0.2), -1)
        else:  # an office or a bank: desks, screens, a poster
            cv2.rectangle(cell, (int(0.6 * w), int(0.2 * h)), (int(0.85 * w), int(0.5 * h)), tuple(float(c) for c in rng.uniform(0.2, 0.9, 3)), -1)
            for dx in (0.08, 0.52):
                x = int(dx * w)
                cv2.rectangle(cell, (x, int(0.68 * h)), (x + int(0.4 * w), int(0.71 * h)), (0.55, 0.55, 0.58), -1)
                cv2.rectangle(cell, (x + int(0.02 * w), int(0.71 * h)), (x + int(0.38 * w), floor_y), (0.4, 0.4, 0.42), -1)
                cv2.rectangle(cell, (x + int(0.12 * w), int(0.56 * h)), (x + int(0.26 * w), int(0.67 * h)), (0.1, 0.1, 0.12), -1)
        # Through the glass: a soft light fall-off from the ceiling and a faint diagonal reflection.
        yy, xx = np.mgrid[0:h, 0:w] / h
        cell *= (1.0 - 0.25 * yy)[..., None]
        cell += 0.08 * _smooth_step(1 - np.abs(xx - yy * 0.6 - 0.3) / 0.08, 0, 1)[..., None]
        img[tops:tops + h, x0:x0 + w] = cell
    img[:tops], img[tops + h:] = img[tops], img[tops + h - 1]  # rows no window maps: the edges'
    return _tinted_picture(img, tint, float(img[tops:tops + h].mean())), np.full((n, n), 0.05), np.full((n, n), 0.5)


def _tinted_picture(img: np.ndarray, tint: np.ndarray, mean: float) -> np.ndarray:
    """A picture (``mean`` its average over what is mapped) scaled to average ``tint``, and
    clipped by keeping the hue: a lit wall stays warm, not white."""
    out = img * (tint / mean)
    return out / np.maximum(out.max(axis=2, keepdims=True), 1.0)


def _cell_uv(u0: float, v0: float, side: float, size_px: int) -> tuple[float, float, float, float]:
    """(u0, v0, u1, v1) of a square cell of an image, a texel inset so no neighbour bleeds in."""
    inset = 1.0 / size_px
    return u0 + inset, v0 + inset, u0 + side - inset, v0 + side - inset


def shop_window_uv(variant: int) -> tuple[float, float, float, float]:
    """(u0, v0, u1, v1) of interior ``variant`` in the shop-interior image (its middle band)."""
    w = 1.0 / SHOP_VARIANTS
    return _cell_uv(variant * w, 0.5 - w / 2, w, SHOP_INTERIOR_SIZE_PX)


# What an upper-floor window shows: ROOM_VARIANTS rooms in a ROOM_GRID × ROOM_GRID image, one
# per window (scenes/city.py: seeded per window).
ROOM_SIZE_PX = 1024
ROOM_GRID = 4
ROOM_VARIANTS = ROOM_GRID * ROOM_GRID


def _room_interior(rng, tint):
    """Rooms behind windows, tinted by the window's colour (dim glass by day, a lit room's
    warm light at night, when the window glows in these colours): a wall of its own colour,
    a ceiling lamp's pool or a floor lamp, curtains open, half or drawn, or blinds part way
    down, furniture's dark tops along the sill, now and then a television's blue; a frame
    round the glass and sometimes a mullion."""
    n = ROOM_SIZE_PX
    c = n // ROOM_GRID
    img = np.zeros((n, n, 3), np.float64)
    frames = np.zeros((n, n), bool)
    yy, xx = np.mgrid[0:c, 0:c] / c
    walls = np.array([[0.92, 0.85, 0.72], [0.85, 0.8, 0.7], [0.75, 0.8, 0.85], [0.78, 0.84, 0.74], [0.9, 0.9, 0.88], [0.8, 0.7, 0.62]])
    for k in range(ROOM_VARIANTS):
        r0, c0 = (k // ROOM_GRID) * c, (k % ROOM_GRID) * c
        cell = np.broadcast_to(walls[rng.integers(len(walls))], (c, c, 3)).copy()
        lx = rng.uniform(0.25, 0.75)
        if rng.random() < 0.6:  # a ceiling lamp's pool of light on the back wall
            cell *= (0.4 + 0.8 * np.exp(-(((xx - lx) / 0.3) ** 2 + (yy / 0.4) ** 2)))[..., None]
        else:  # a floor lamp to one side
            cell *= (0.4 + 0.8 * np.exp(-(((xx - lx) / 0.2) ** 2 + ((yy - 0.55) / 0.3) ** 2)))[..., None]
            cv2.circle(cell, (int(lx * c), int(0.5 * c)), int(0.05 * c), (1.0, 0.95, 0.85), -1, cv2.LINE_AA)
        for _ in range(int(rng.integers(0, 3))):  # furniture along the bottom: a sofa's back, a shelf, a plant
            x0, x1 = sorted(rng.uniform(0.0, 1.0, 2))
            top = rng.uniform(0.6, 0.85)
            shade = tuple(float(v) for v in rng.uniform(0.1, 0.45) * np.array([1.0, 0.9, 0.8]))
            cv2.rectangle(cell, (int(x0 * c), int(top * c)), (int(x1 * c), c), shade, -1)
        if rng.random() < 0.15:  # a television's glow
            tx = rng.uniform(0.2, 0.6)
            cv2.rectangle(cell, (int(tx * c), int(0.55 * c)), (int((tx + 0.22) * c), int(0.72 * c)), (0.45, 0.6, 0.95), -1)
        curtain = np.array(rng.uniform(0.15, 0.9, 3))
        kind = rng.choice(["open", "sides", "half", "drawn", "blinds"], p=[0.2, 0.3, 0.15, 0.15, 0.2])
        folds = 0.8 + 0.2 * np.sin(xx * c * 0.35) ** 2
        if kind in ("sides", "half", "drawn"):
            reach = {"sides": 0.18, "half": 0.35, "drawn": 0.5}[kind]
            cover = (xx < reach) | (xx > 1 - reach)
            lit_through = 0.7 if kind == "drawn" else 0.55  # the room's light through the cloth
            cell = np.where(cover[..., None], curtain[None, None, :] * folds[..., None] * lit_through, cell)
        elif kind == "blinds":
            down = rng.uniform(0.3, 0.9)
            slats = (yy < down) & ((yy * c) % 10 < 8)
            cell = np.where(slats[..., None], np.array([0.85, 0.83, 0.78]) * (0.85 + 0.15 * ((yy * c) % 10 / 8))[..., None], cell)
        # The glass' faint reflection; the frame round it (and a mullion in some) comes after the tint.
        cell += 0.05 * _smooth_step(1 - np.abs(xx - yy * 0.7 - 0.2) / 0.1, 0, 1)[..., None]
        img[r0:r0 + c, c0:c0 + c] = cell
        frames[r0:r0 + c, c0:c0 + c] = (xx < 0.04) | (xx > 0.96) | (yy < 0.04) | (yy > 0.96) | ((np.abs(xx - 0.5) < 0.02) & (rng.random() < 0.5))
    out = _tinted_picture(img, 0.85 * tint, float(img.mean()))
    out[frames] = 0.25 * tint
    return out, np.full((n, n), 0.05), np.full((n, n), 0.5)


def room_uv(variant: int) -> tuple[float, float, float, float]:
    """(u0, v0, u1, v1) of room ``variant`` in the room-interior image."""
    w = 1.0 / ROOM_GRID
    row, col = divmod(variant, ROOM_GRID)
    return _cell_uv(col * w, 1.0 - (row + 1) * w, w, ROOM_SIZE_PX)  # image rows from the top; UV v from the bottom


# Shop signs: one square image holds SIGN_ROWS names, one per band (each SIGN_ROWS : 1); a
# sign's quads map their share of one band (scenes/city.py), so its lettering runs across the
# shop's bays at the letters' own proportions.
SIGN_NAMES = ("CAFE", "BAKERY", "PHARMACY", "BOOKS", "PIZZA", "BANK", "FLOWERS", "MARKET",
              "OPTICIAN", "SHOES", "BARBER", "SUSHI", "DELI", "HOTEL", "TOYS", "FITNESS")
SIGN_ROWS = len(SIGN_NAMES)
# Which interior (the shop-interior image's columns: shelves, clothes, café, office) each sells in.
SIGN_INTERIOR = {"CAFE": 2, "BAKERY": 2, "PHARMACY": 0, "BOOKS": 0, "PIZZA": 2, "BANK": 3, "FLOWERS": 0, "MARKET": 0,
                 "OPTICIAN": 1, "SHOES": 1, "BARBER": 3, "SUSHI": 2, "DELI": 2, "HOTEL": 3, "TOYS": 0, "FITNESS": 1}
SIGN_SIZE_PX = 1024
_SIGN_FONTS = (cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX, cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_SIMPLEX)


def sign_row_uv(row: int) -> tuple[float, float]:
    """(v at the band's bottom, v at its top) of sign ``row``, inset a little so the
    neighbouring band never bleeds in."""
    band = 1.0 / SIGN_ROWS
    top = 1.0 - row * band
    return top - band + 0.08 * band, top - 0.08 * band


def _shop_signs(rng, tint):
    """Bands of shop names in capitals on the sign's colour, white on dark colours and near
    black on light ones, each in a seeded Hershey font with a thin rule above and below."""
    n, band = SIGN_SIZE_PX, SIGN_SIZE_PX // SIGN_ROWS
    luma = float(tint @ np.array([0.2126, 0.7152, 0.0722]))
    ink = np.array([0.08, 0.08, 0.09]) if luma > 0.55 else np.array([0.97, 0.96, 0.93])
    base = _tint(tint, 1 + 0.03 * fbm(rng, n, beta=2.5))
    mask = np.zeros((n, n), np.uint8)
    for row, name in enumerate(SIGN_NAMES):
        font = _SIGN_FONTS[int(rng.integers(len(_SIGN_FONTS)))]
        thick = 3 + int(rng.integers(3))
        (w, h), _ = cv2.getTextSize(name, font, 1.0, thick)
        scale = min(0.5 * band / h, 0.7 * n / w)  # letters half the band tall, at most 70 % of its length
        thick = max(2, int(round(thick * scale)))
        (w, h), _ = cv2.getTextSize(name, font, scale, thick)
        y0 = row * band
        cv2.putText(mask, name, ((n - w) // 2, y0 + (band + h) // 2), font, scale, 255, thick, cv2.LINE_AA)
        for y in (y0 + int(0.12 * band), y0 + int(0.88 * band)):
            cv2.line(mask, (int(0.05 * n), y), (int(0.95 * n), y), 160, 2, cv2.LINE_AA)
    m = mask.astype(np.float64) / 255.0
    return _mix(base, np.broadcast_to(ink, base.shape), m), 0.45 - 0.2 * m, 0.5 + 0.3 * m


def _wood(rng, tint):
    cell, ey, _ = grid_cells(8, 1)  # planks 0.125 m wide, along x, on a 1 m tile
    gap = 1 - _smooth_step(ey, 0.4, 1.3)
    grain = fbm(rng, beta=2.0, stretch=(8.0, 0.5))
    rings = 0.5 + 0.5 * np.sin(grain * 6.0)
    plank = _per_cell(rng, cell, 0.08)
    lum = plank * (0.85 + 0.25 * rings) * (1 - 0.5 * gap)
    return _tint(tint, lum), 0.5 + 0.1 * rings + 0.3 * gap, 0.6 - 0.5 * gap + 0.05 * rings


def _metal(rng, tint):
    brushed = fbm(rng, beta=1.2, stretch=(12.0, 0.3))
    scratches = _smooth_step(fbm(rng, beta=0.6, stretch=(4.0, 0.4)), 2.2, 3.0)
    smudge = fbm(rng, beta=3.0)
    lum = 1 + 0.05 * brushed + 0.06 * scratches - 0.04 * smudge
    return _tint(tint, lum), 0.35 + 0.05 * brushed + 0.1 * smudge.clip(-1, 1), 0.5 + 0.05 * brushed - 0.2 * scratches


@dataclass(frozen=True)
class TextureKind:
    draw: Callable
    tile_m: tuple[float, float]  # metres one image covers (u, v) at texture_scale_m = 1
    default_rgb: tuple[int, int, int]
    description: str
    version: int = 1  # part of the cache's file names: a changed generator is not read from an old cache
    size_px: int = SIZE_PX  # the images' side
    tiles_vertically: bool = True  # False: a picture with a top and a bottom (periodic across only)
    # A glowing surface with this image shines at this share of the renderer's emission
    # strength: a lit shop's interior at the full strength was a white panel in Cycles (0.25
    # of it still was); at 0.05 its shelves read.
    glow: float = 1.0
    # After dark, this flat colour instead of the image (a daylight view is black glass); None: the image.
    night_rgb: tuple[int, int, int] | None = None


KINDS: dict[str, TextureKind] = {
    "asphalt": TextureKind(_asphalt, (12.0, 12.0), (62, 62, 66), "asphalt: aggregate, patches of newer asphalt, wear, cracks", version=2,
                           size_px=ASPHALT_SIZE_PX),
    "paving": TextureKind(_paving, (2.0, 2.0), (178, 172, 162), "paving slabs 0.5 m, staggered, stains"),
    "kerb": TextureKind(_kerb, (1.0, 1.0), (160, 158, 152), "kerb stones 1 m long"),
    "brick": TextureKind(_brick, (1.8, 2.4), (168, 90, 70), "running-bond brick 0.225 × 0.075 m with mortar"),
    "concrete": TextureKind(_concrete, (2.4, 2.4), (185, 182, 175), "board-formed concrete panels, tie holes, rain streaks"),
    "glass_facade": TextureKind(_glass_facade, (3.0, 3.2), (90, 95, 105), "curtain wall: one 3 m bay of one 3.2 m storey, spandrel, frames"),
    "night_facade": TextureKind(_night_facade, (3.0 * NIGHT_FACADE_BAYS, 3.2 * NIGHT_FACADE_BAYS), (90, 95, 105),
                                "curtain wall after dark: 8 × 8 bays, a quarter of the panes lit (glowing)", size_px=NIGHT_FACADE_SIZE_PX, glow=0.15),
    "grass": TextureKind(_grass, (2.0, 2.0), (80, 125, 55), "grass with dry and bare patches"),
    "bark": TextureKind(_bark, (1.0, 1.0), (95, 72, 50), "tree bark, vertical furrows"),
    "foliage": TextureKind(_foliage, (1.0, 1.0), (65, 115, 50), "leaf clumps"),
    "floor_tiles": TextureKind(_floor_tiles, (1.2, 1.2), (200, 195, 185), "polished 0.6 m floor tiles with grout and veins"),
    "plaster": TextureKind(_plaster, (2.0, 2.0), (225, 220, 205), "painted plaster"),
    "ceiling_tiles": TextureKind(_ceiling_tiles, (2.4, 2.4), (214, 213, 206), "suspended ceiling: 0.6 m fissured tiles in a T-bar grid, some stained",
                                 size_px=CEILING_SIZE_PX),
    "shop_signs": TextureKind(_shop_signs, (1.0, 1.0), (180, 40, 40), "shop names, one band each (MeshShape.uv picks one)",
                              size_px=SIGN_SIZE_PX),
    "room_interior": TextureKind(_room_interior, (1.0, 1.0), (255, 205, 130), "rooms behind upper-floor windows (MeshShape.uv: one per window)",
                                 size_px=ROOM_SIZE_PX, glow=0.15),
    "shop_interior": TextureKind(_shop_interior, (1.0, 1.0), (255, 235, 190), "shop interiors through the glass (MeshShape.uv: one per window)",
                                 size_px=SHOP_INTERIOR_SIZE_PX, tiles_vertically=False, glow=0.05),
    "window_view": TextureKind(_window_view, (1.0, 1.0), (196, 214, 232), "the sky, roofs and trees through a high window (MeshShape.uv: a pane's part)",
                               size_px=WINDOW_VIEW_SIZE_PX, tiles_vertically=False, night_rgb=(18, 22, 28)),
    "wood": TextureKind(_wood, (1.0, 1.0), (150, 105, 65), "wooden planks 0.125 m with grain"),
    "metal": TextureKind(_metal, (1.0, 1.0), (160, 162, 165), "brushed metal"),
}


def generate(kind: str, rgb: tuple[int, int, int] | None = None, seed: int = 0) -> TextureMaps:
    """The maps of ``kind`` tinted towards ``rgb`` (sRGB bytes; the kind's own colour if None),
    the same for the same arguments."""
    if kind not in KINDS:
        raise KeyError(f"unknown texture {kind!r}; known: {', '.join(KINDS)}")
    spec = KINDS[kind]
    tint = np.asarray(rgb if rgb is not None else spec.default_rgb, dtype=np.float64) / 255.0
    # One stream per (kind, seed): kinds do not share random numbers.
    digest = hashlib.sha256(f"{kind}:{seed}".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
    albedo, rough, height = spec.draw(rng, tint)
    size = albedo.shape[:2]
    rough = np.broadcast_to(rough, size)
    height = np.broadcast_to(height, size)
    to8 = lambda a: np.clip(np.rint(np.asarray(a, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)  # noqa: E731
    return TextureMaps(to8(albedo), to8(rough), to8(height))


def uv_tile_m(kind: str, scale: float = 1.0) -> tuple[float, float]:
    """Metres one image covers on a surface along (u, v)."""
    u, v = KINDS[kind].tile_m
    return u * scale, v * scale


def _write_png(path: Path, image: np.ndarray) -> None:
    """Atomically (several processes may make the same texture at once)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        if not cv2.imwrite(tmp, image, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            raise OSError(f"could not write {tmp}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def texture_files(kind: str, rgb: tuple[int, int, int] | None = None, seed: int = 0,
                  cache_dir: Path = CACHE_DIR) -> tuple[Path, Path]:
    """(albedo PNG, surface PNG: R roughness, G height) of a texture, made if not cached."""
    r, g, b = rgb if rgb is not None else KINDS[kind].default_rgb
    version = KINDS[kind].version
    stem = f"{kind}_s{seed}_{r:02x}{g:02x}{b:02x}" + (f"_v{version}" if version > 1 else "")
    albedo_path, surface_path = cache_dir / f"{stem}_albedo.png", cache_dir / f"{stem}_surface.png"
    if not (albedo_path.exists() and surface_path.exists()):
        maps = generate(kind, (r, g, b), seed)
        _write_png(albedo_path, cv2.cvtColor(maps.albedo_rgb, cv2.COLOR_RGB2BGR))
        zero = np.zeros_like(maps.height)
        _write_png(surface_path, np.dstack([zero, maps.height, maps.roughness]))  # BGR order: R = roughness
    return albedo_path, surface_path

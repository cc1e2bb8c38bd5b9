"""A person's texture atlas, painted with NumPy and OpenCV from their identity.

One 256×256 image per identity holds their skin, face, hair, clothes (colours, stripes,
checks, prints, logos, seams, collars, zips), shoes and accessories, in the rectangles of
:data:`scenes.people.model.RECTS`. Every texel is painted from its (azimuth, height) on
the body, so a stripe runs around the torso and the face sits at the front of the head.
Fabric and skin get a faint seeded noise: flat colour reads as plastic.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from scenes.people.identity import PERSON_BITS, Identity
from scenes.people.model import ATLAS_PX, RECTS, U_MARGIN, PersonModel

_LIP_SHADE = (0.78, 0.6, 0.62)  # lips: the skin darker and redder (a fixed lip colour is lighter than dark skin)
_SCLERA_RGB = (225, 220, 215)
_SCLERA_SKIN = 0.6  # the sclera seen from metres away is mostly in the lids' shade: part skin


# The helmet's visor in its shell's cylindrical map (0.5 = the front; v from the top down).
HELMET_VISOR_HALF_AZIMUTH, HELMET_VISOR_V = 0.17, (0.30, 0.52)


def _grid(rect: str) -> tuple[np.ndarray, np.ndarray]:
    """The (azimuth u, height v) of every texel of a rectangle (v = 0 at its top row)."""
    x0, y0, w, h = RECTS[rect]
    xs = (np.arange(w) + 0.5) / w * (1 + 2 * U_MARGIN) - U_MARGIN
    ys = (np.arange(h) - 0.0) / max(h - 1, 1)
    return np.meshgrid(xs, ys)


def _rgb(c) -> np.ndarray:
    return np.asarray(c, dtype=np.float32)


def _noise(rng: np.random.Generator, shape, scale_px: float, amount: float) -> np.ndarray:
    """Smooth multiplicative noise around 1 (blurred white noise)."""
    n = rng.standard_normal(shape).astype(np.float32)
    n = cv2.GaussianBlur(n, (0, 0), scale_px)
    n /= max(float(n.std()), 1e-6)
    return 1.0 + amount * n


def _pattern(kind: str, u: np.ndarray, v: np.ndarray, base, accent, rng: np.random.Generator, rows_per_unit: float) -> np.ndarray:
    base, accent = _rgb(base), _rgb(accent)
    out = np.broadcast_to(base, u.shape + (3,)).copy()
    if kind == "stripes":
        period = rng.uniform(0.06, 0.16)
        mask = (v / period) % 1.0 < rng.uniform(0.3, 0.55)
        out[mask] = accent
    elif kind == "checks":
        n_u, period = int(rng.integers(8, 16)), rng.uniform(0.08, 0.16)
        a = (np.floor(u * n_u) + np.floor(v / period)) % 2 == 0
        lines = ((u * n_u) % 1.0 < 0.18) | ((v / period) % 1.0 < 0.18)
        out[a] = 0.75 * base + 0.25 * accent
        out[lines] = 0.5 * out[lines] + 0.5 * accent
    elif kind == "print":  # scattered dots / flowers, periodic around the body
        count = int(rng.integers(25, 60))
        cu, cv_ = rng.random(count), rng.random(count)
        r = rng.uniform(0.02, 0.05)
        for a, b in zip(cu, cv_):
            du = (u - a + 0.5) % 1.0 - 0.5
            mask = (du / r) ** 2 + ((v - b) / (r * rows_per_unit)) ** 2 < 1.0
            out[mask] = accent
    return out


def _logo(img: np.ndarray, rect: str, u_centre: float, v_centre: float, colour, rng: np.random.Generator) -> None:
    """A chest print: a few letters or a shape, drawn at the front."""
    x0, y0, w, h = RECTS[rect]
    cx = int(x0 + (u_centre + U_MARGIN) / (1 + 2 * U_MARGIN) * w)
    cy = int(y0 + v_centre * (h - 1))
    colour = tuple(int(c) for c in colour)
    if rng.random() < 0.5:
        letters = "".join(chr(ord("A") + int(k)) for k in rng.integers(0, 26, size=int(rng.integers(2, 5))))
        scale = 0.32
        (tw, th), _ = cv2.getTextSize(letters, cv2.FONT_HERSHEY_DUPLEX, scale, 1)
        cv2.putText(img, letters, (cx - tw // 2, cy + th // 2), cv2.FONT_HERSHEY_DUPLEX, scale, colour, 1, cv2.LINE_AA)
    else:
        r = int(rng.integers(5, 9))
        if rng.random() < 0.5:
            cv2.circle(img, (cx, cy), r, colour, -1, cv2.LINE_AA)
        else:
            pts = np.array([[cx, cy - r], [cx + r, cy + r], [cx - r, cy + r]], np.int32)
            cv2.fillConvexPoly(img, pts, colour, cv2.LINE_AA)


def _paint_rect(img: np.ndarray, rect: str, colours: np.ndarray) -> None:
    x0, y0, w, h = RECTS[rect]
    img[y0:y0 + h, x0:x0 + w] = np.clip(colours, 0, 255).astype(np.uint8)


def _torso(ident: Identity, model: PersonModel, rng) -> np.ndarray:
    u, v = _grid("torso")  # v: 0 at the neck, 1 at the crotch
    H = ident.height_m
    z = model.layout.axes["torso"][3] * -1 - v * (model.layout.axes["torso"][3] * -1 - model.layout.axes["torso"][4] * -1)
    z_frac = z / H  # height as a fraction of the body's
    skin = _rgb(ident.skin_rgb)
    top = _pattern(ident.top_pattern if ident.top_pattern != "logo" else "plain", u, v, ident.top_rgb, ident.top_pattern_rgb, rng, 1.0)
    bottom = _pattern("plain", u, v, ident.bottom_rgb, ident.bottom_rgb, rng, 1.0)
    waist = 0.585 if ident.top != "coat" else 0.5
    out = np.where((z_frac > waist)[..., None], top, bottom)
    if ident.top == "dress":
        out = top
    # Neckline: skin above a collar line (V for shirts, round for t-shirts), hood at the back.
    front = np.abs(u - 0.5)
    neck = 0.835 - (0.03 if ident.top in ("tshirt", "dress") else 0.0) - np.where(front < 0.08, (0.08 - front) * (0.5 if ident.top == "shirt" else 0.2), 0)
    out[z_frac > neck] = skin
    if ident.top in ("shirt", "jacket", "coat"):  # buttons or a zip down the front
        line = (np.abs(u - 0.5) < 0.006) & (z_frac > waist - 0.02) & (z_frac < neck - 0.005)
        out[line] = 0.55 * out[line]
    if ident.top in ("jacket", "coat") and rng.random() < 0.6:  # open: the shirt shows
        inner = (np.abs(u - 0.5) < 0.045) & (z_frac > waist) & (z_frac < neck)
        out[inner] = _rgb((235, 235, 235)) if rng.random() < 0.5 else _rgb((40, 40, 45))
    if ident.top == "hoodie":
        hood = (np.abs(u - 0.5) > 0.38) & (z_frac > 0.76) & (z_frac < neck + 0.02)
        out[hood] = 0.8 * out[hood]
    # A belt or waistband.
    band = np.abs(z_frac - waist) < 0.007
    if ident.top not in ("dress", "coat"):
        out[band] = 0.45 * out[band] if ident.bottom != "skirt" else out[band]
    if "shoulder_bag" in ident.accessories or "backpack" in ident.accessories:  # straps
        acc = _rgb(ident.accessory_rgb) * 0.7
        if "backpack" in ident.accessories:
            for c in (0.34, 0.66):
                strap = (np.abs(u - c) < 0.015) & (z_frac > 0.62) & (z_frac < 0.82)
                out[strap] = acc
        else:
            diag = np.abs((u - 0.5) - (z_frac - 0.7) * 1.5) < 0.02
            out[diag & (z_frac > 0.55) & (z_frac < 0.82) & (np.abs(u - 0.5) < 0.3)] = acc
    out *= _noise(rng, u.shape, 1.0, 0.04)[..., None]
    # Folds: soft horizontal shading bands.
    out *= (1.0 - 0.05 * np.sin(v * 37.0 + rng.uniform(0, 6)) ** 2)[..., None]
    return out


def _limb(ident: Identity, rect: str, rng, leg: bool) -> np.ndarray:
    u, v = _grid(rect)  # v: 0 at the shoulder or hip, 1 at the hand or the floor
    skin = _rgb(ident.skin_rgb)
    if leg:
        if ident.bottom == "shorts":
            cover = 0.42
        elif ident.bottom == "skirt" or ident.top in ("dress",):
            cover = 0.0
        else:
            cover = 0.93
        cloth = _pattern("plain", u, v, ident.bottom_rgb, ident.bottom_rgb, rng, 1.0)
        if ident.top == "dress" or ident.bottom == "skirt":
            tights = rng.random() < 0.4
            skin_part = np.broadcast_to(_rgb((35, 30, 30)) if tights else skin, u.shape + (3,)).copy()
            out = skin_part
        else:
            out = np.where((v < cover)[..., None], cloth, skin)
            if ident.bottom == "jeans":  # the outer seam
                seam = np.abs(u - (0.25 if rect.endswith("l") else 0.75)) < 0.01
                out[seam & (v < cover)] *= 0.8
        shoe = v > 0.915
        out[shoe] = _rgb(ident.shoes_rgb)
        sole = v > 0.99
        out[sole] = _rgb((30, 30, 30)) if ident.shoes_rgb[0] > 128 else _rgb((200, 200, 200))
    else:
        cover = {"short": 0.3, "long": 0.8}[ident.sleeves]
        cloth = _pattern(ident.top_pattern if ident.top_pattern in ("stripes", "checks", "print") else "plain", u, v * 0.6,
                         ident.top_rgb, ident.top_pattern_rgb, rng, 1.0)
        out = np.where((v < cover)[..., None], cloth, skin)
        cuff = np.abs(v - cover) < 0.012
        out[cuff] *= 0.8
    out *= _noise(rng, u.shape, 1.0, 0.04)[..., None]
    return out


def _head(ident: Identity, model: PersonModel, rng) -> np.ndarray:
    u, v = _grid("head")  # v: 0 at the crown, 1 under the chin
    face = model.layout.face_uv
    skin = _rgb(ident.skin_rgb)
    out = np.broadcast_to(skin, u.shape + (3,)).copy()
    x0, y0, w, h = RECTS["head"]

    def px(name):
        uu, vv = face[name]
        return ((uu + U_MARGIN) / (1 + 2 * U_MARGIN) * w, vv * (h - 1))

    # Shading that gives the face relief under flat light: darker sockets, lighter cheeks.
    ex, ey = px("left_eye")
    rx, _ = px("right_eye")
    nx, ny = px("nose")
    mx, my = px("mouth")
    bx, by = px("brow")
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    face_w = abs(ex - rx)
    # Relief under flat light, the cue a face detector keys on: dark sockets and brows across
    # a lighter nose bridge and cheeks, a darker mouth. The sockets' shade is applied once the
    # eyes are drawn: the eyeball sits in the socket, so its white is shaded too (unshaded, it
    # shone from a dark face as two bright spots).
    socket = np.ones_like(xx)
    for cx in (ex, rx):
        d = ((xx - cx) / (0.42 * face_w)) ** 2 + ((yy - ey + 0.05 * face_w) / (0.3 * face_w)) ** 2
        socket *= 1.0 - 0.45 * np.exp(-d)
    bridge = ((xx - 0.5 * (ex + rx)) / (0.16 * face_w)) ** 2 + ((yy - 0.5 * (ey + ny)) / (0.45 * face_w)) ** 2
    out *= (1.0 + 0.1 * np.exp(-bridge))[..., None]
    for cx in (ex, rx):  # cheeks
        d = ((xx - cx) / (0.35 * face_w)) ** 2 + ((yy - 0.5 * (ny + my)) / (0.25 * face_w)) ** 2
        out *= (1.0 + 0.06 * np.exp(-d))[..., None]
    # Hair on the scalp: above a hairline (higher at the front), unless bald.
    hair = _rgb(ident.hair_rgb)
    front = np.clip(1.0 - np.abs(u - 0.5) / 0.22, 0, 1)  # 1 at the face's centre
    hairline_v = by - 0.1 * h - 0.06 * h * front  # pixels from the top: a forehead above the brows
    hairline_v = np.where(np.abs(u - 0.5) < 0.22, hairline_v, (ey + 0.25 * (ny - ey)))  # sides and back lower
    if ident.hair_style != "bald":
        scalp = yy < hairline_v
        out[scalp] = hair * _noise(rng, u.shape, 0.7, 0.08)[scalp][..., None]
        if ident.hair_style in ("long", "medium", "ponytail"):
            back = (np.abs(u - 0.5) > 0.3) & (yy < my + 0.1 * h)
            out[back] = hair
    # Eyebrows, eyes (white, iris, pupil), nose shadow, lips; a beard; glasses.
    dark = hair * 0.8 if ident.hair_style != "bald" else skin * 0.45
    def pt(x, y):
        return int(round(x)), int(round(y))

    brow_px = max(1, int(round(0.1 * face_w)))
    sclera = (1 - _SCLERA_SKIN) * _rgb(_SCLERA_RGB) + _SCLERA_SKIN * skin
    for cx in (ex, rx):
        cv2.ellipse(out, pt(cx, by), (max(2, int(0.3 * face_w)), max(1, int(0.06 * face_w))), 0, 190, 350, dark.tolist(), brow_px, cv2.LINE_AA)
        cv2.ellipse(out, pt(cx, ey), (max(2, int(0.17 * face_w)), max(1, int(0.08 * face_w))), 0, 0, 360, sclera.tolist(), -1, cv2.LINE_AA)
        iris = np.minimum(_rgb((55, 40, 28) if rng.random() < 0.7 else (60, 90, 120)), 0.4 * skin)  # darker than any skin
        cv2.circle(out, pt(cx, ey), max(1, int(0.117 * face_w)), iris.tolist(), -1, cv2.LINE_AA)
        cv2.circle(out, pt(cx, ey), max(1, int(0.035 * face_w)), (10, 10, 10), -1, cv2.LINE_AA)
        cv2.ellipse(out, pt(cx, ey), (max(2, int(0.18 * face_w)), max(1, int(0.09 * face_w))), 0, 180, 360,
                    (skin * 0.3).tolist(), max(1, int(round(0.05 * face_w))), cv2.LINE_AA)  # upper lid and lashes
    out *= socket[..., None]
    for side in (-1, 1):  # the nose's sides and tip
        cv2.line(out, pt(nx + side * 0.12 * face_w, ey + 0.15 * face_w), pt(nx + side * 0.14 * face_w, ny), (skin * 0.8).tolist(), 1, cv2.LINE_AA)
    cv2.ellipse(out, pt(nx, ny + 0.02 * h), (max(2, int(0.16 * face_w)), max(1, int(0.05 * face_w))), 0, 0, 180, (skin * 0.55).tolist(), 1, cv2.LINE_AA)
    lips = skin * _rgb(_LIP_SHADE)
    cv2.ellipse(out, pt(mx, my), (max(2, int(0.23 * face_w)), max(1, int(0.07 * face_w))), 0, 0, 360, lips.tolist(), -1, cv2.LINE_AA)
    cv2.line(out, pt(mx - 0.23 * face_w, my), pt(mx + 0.23 * face_w, my), (skin * 0.4).tolist(), max(1, int(round(0.03 * face_w))), cv2.LINE_AA)
    if ident.beard:  # jaw and chin below the nose, the lips left clear
        cx_, cy_ = px("chin")
        jaw = ((xx - mx) / (0.62 * face_w)) ** 2 + ((yy - 0.5 * (ny + cy_)) / (0.75 * (cy_ - ny) + 1.0)) ** 2 < 1.0
        lips_clear = ((xx - mx) / (0.32 * face_w)) ** 2 + ((yy - my) / (0.12 * face_w + 1.0)) ** 2 < 1.0
        beard = jaw & (yy > ny + 0.03 * h) & ~lips_clear
        out[beard] = 0.55 * out[beard] + 0.45 * hair  # stubble to a full beard: the cheeks still read
    if "glasses" in ident.accessories:
        frame = (25, 25, 25)
        for cx in (ex, rx):
            cv2.ellipse(out, (int(round(cx)), int(round(ey))), (max(3, int(0.3 * face_w)), max(2, int(0.2 * face_w))), 0, 0, 360, frame, 1, cv2.LINE_AA)
        cv2.line(out, (int(rx + 0.3 * face_w), int(ey)), (int(ex - 0.3 * face_w), int(ey)), frame, 1, cv2.LINE_AA)
    out *= _noise(rng, u.shape, 1.5, 0.03)[..., None]
    return out


def _patch(rect: str, rgb, rng, amount: float = 0.08) -> np.ndarray:
    u, _ = _grid(rect)
    return np.broadcast_to(_rgb(rgb), u.shape + (3,)) * _noise(rng, u.shape, 0.8, amount)[..., None]


def paint_atlas(model: PersonModel) -> np.ndarray:
    """The ATLAS_PX × ATLAS_PX × 3 uint8 sRGB atlas of ``model``'s identity (rows from the top)."""
    ident = model.identity
    rng = np.random.default_rng([ident.identity & PERSON_BITS, 0xA71A5])  # a rider's bits (identity.RIDER_BIT) leave the clothes as they are
    img = np.zeros((ATLAS_PX, ATLAS_PX, 3), np.uint8)
    _paint_rect(img, "torso", _torso(ident, model, rng))
    if ident.top_pattern == "logo" and ident.top not in ("coat",):
        z_chest = 0.72 * ident.height_m
        ax = model.layout.axes["torso"]
        v_chest = (-z_chest - ax[3]) / (ax[4] - ax[3])
        _logo(img, "torso", 0.5, float(v_chest), ident.top_pattern_rgb, rng)
    head = np.ascontiguousarray(_head(ident, model, rng))
    _paint_rect(img, "head", head)
    for s in "lr":
        _paint_rect(img, f"arm_{s}", _limb(ident, f"arm_{s}", rng, leg=False))
        _paint_rect(img, f"leg_{s}", _limb(ident, f"leg_{s}", rng, leg=True))
    _paint_rect(img, "hair", _patch("hair", ident.hair_rgb, rng, 0.12))
    hat = _patch("hat", ident.accessory_rgb, rng)
    if "helmet" in ident.accessories:  # the visor: dark glass across the front at the eyes
        u, v = _grid("hat")
        visor = (np.abs(u - 0.5) < HELMET_VISOR_HALF_AZIMUTH) & (v > HELMET_VISOR_V[0]) & (v < HELMET_VISOR_V[1])
        hat = np.where(visor[..., None], _rgb((18, 20, 24)), hat)
    if "cycling_helmet" in ident.accessories:  # vents: dark slots running front to back over the top
        u, v = _grid("hat")
        vents = (np.abs(np.sin(u * 2 * np.pi * 5)) > 0.8) & (v > 0.08) & (v < 0.55)
        hat = np.where(vents[..., None], _rgb((25, 25, 28)), hat)
    _paint_rect(img, "hat", hat)
    _paint_rect(img, "bag", _patch("bag", ident.accessory_rgb, rng))
    _paint_rect(img, "case", _patch("case", (50, 55, 65) if rng.random() < 0.6 else ident.accessory_rgb, rng, 0.03))
    skirt_rgb = ident.top_rgb if ident.top in ("dress", "coat") else ident.bottom_rgb
    u, v = _grid("skirt")
    pattern = ident.top_pattern if ident.top == "dress" and ident.top_pattern in ("stripes", "checks", "print") else "plain"
    _paint_rect(img, "skirt", _pattern(pattern, u, v, skirt_rgb, ident.top_pattern_rgb, rng, 1.0) * _noise(rng, u.shape, 1.0, 0.04)[..., None])
    return img


@lru_cache(maxsize=512)
def atlas(identity: int) -> np.ndarray:
    from scenes.people.model import person_model

    out = paint_atlas(person_model(identity))
    out.setflags(write=False)
    return out

"""Who a person is: every visible attribute, drawn from one integer identity.

The same identity gives the same person in every camera, after leaving and coming back,
across server restarts and world replays: the attributes are a pure function of the
identity (NumPy's PCG64 seeded with it), and the identity of a walker is a hash of the
scene's seed and the walker's name (:func:`identity_for`).
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass

import numpy as np

TOPS = ("tshirt", "shirt", "jacket", "coat", "hoodie", "sweater", "dress")
BOTTOMS = ("trousers", "jeans", "shorts", "skirt")
HAIR_STYLES = ("bald", "short", "medium", "long", "ponytail", "bun")
PATTERNS = ("plain", "stripes", "checks", "print", "logo")
ACCESSORIES = ("backpack", "shoulder_bag", "hat", "glasses", "suitcase")
ACCESSORY_P = (0.3, 0.15, 0.12, 0.22, 0.06)
# Bits above identity_for's 31: a person riding a two-wheeler (no suitcase to pull) and, on a
# motorbike, one in a full-face helmet (instead of a hat). The rest of them is the person of
# the low 31 bits (rider_identity).
RIDER_BIT, HELMET_BIT = 1 << 31, 1 << 32
PERSON_BITS = RIDER_BIT - 1  # the low 31 bits: who the person is
CYCLING_HELMET_BIT = 1 << 33  # a cyclist in a cycling helmet (CYCLING_HELMET_SHARE of them)
CYCLING_HELMET_SHARE = 0.6
HELMETS = ("none", "full_face", "cycling")

# Skin tones (sRGB albedo), light to dark: reflectances a surface has, not how a photograph
# shows them. Luminance 0.45 down to 0.05 (linear), through the ColorChecker's measured "light
# skin" (0.35) and "dark skin" (0.10) patches, with their red-to-green-to-blue ratios; brighter
# albedos (the earlier palette reached 0.71) render as a mannequin's white under the sun.
SKIN_RGB = ((209, 171, 150), (195, 153, 132), (180, 134, 112), (160, 113, 90), (134, 91, 70), (111, 74, 57), (86, 56, 44))
HAIR_RGB = ((20, 17, 15), (45, 32, 24), (85, 58, 38), (140, 100, 60), (200, 160, 100), (225, 200, 150), (150, 150, 150), (120, 40, 25))
# Clothing colours: a realistic street mix (many dark and neutral, some bright).
CLOTH_RGB = (
    (20, 20, 22), (40, 40, 45), (70, 70, 75), (120, 120, 125), (190, 190, 190), (235, 235, 230), (30, 40, 80),
    (50, 70, 120), (90, 120, 170), (25, 60, 45), (80, 100, 60), (110, 80, 55), (160, 130, 90), (200, 180, 140),
    (120, 30, 35), (190, 40, 40), (220, 110, 40), (230, 200, 60), (60, 140, 160), (130, 70, 140), (220, 150, 170),
    (100, 20, 60), (45, 90, 75), (170, 160, 60),
)
DENIM_RGB = ((40, 55, 90), (60, 80, 120), (90, 110, 150), (30, 30, 40), (120, 135, 160))
SHOE_RGB = ((20, 20, 20), (240, 240, 240), (90, 60, 40), (60, 60, 70), (150, 40, 40), (40, 60, 110))


@dataclass(frozen=True)
class Identity:
    identity: int
    build: str  # a base body of scenes.people.body.BUILDS
    height_m: float
    skin_rgb: tuple[int, int, int]
    hair_style: str
    hair_rgb: tuple[int, int, int]
    beard: bool
    top: str
    top_rgb: tuple[int, int, int]
    top_pattern: str
    top_pattern_rgb: tuple[int, int, int]
    sleeves: str  # "short" | "long"
    bottom: str
    bottom_rgb: tuple[int, int, int]
    shoes_rgb: tuple[int, int, int]
    accessories: tuple[str, ...]
    accessory_rgb: tuple[int, int, int]
    phone_when_idle: bool

    def attributes(self) -> dict:
        """What a dataset and a frame header say about this person (JSON-ready)."""
        out = asdict(self)
        out["height_m"] = round(self.height_m, 3)
        out["accessories"] = list(self.accessories)
        out["female"] = self.build.startswith("female") or self.build == "child_girl"
        out["child"] = self.build.startswith("child")
        for k, v in list(out.items()):
            if isinstance(v, tuple):
                out[k] = list(v)
        return out


def identity_for(seed: int, name: str) -> int:
    """The identity of the walker called ``name`` in a world of ``seed`` (31 bits)."""
    return zlib.crc32(f"{seed}:{name}".encode()) & PERSON_BITS


def rider_identity(seed: int, name: str, helmet: str) -> int:
    """The identity of the rider called ``name``: identity_for's with the rider's bits.
    ``helmet``: "full_face" (a motorbike's rider), "cycling" (worn by CYCLING_HELMET_SHARE of
    cyclists, picked by the identity) or "none"."""
    if helmet not in HELMETS:
        raise ValueError(f"helmet {helmet!r}: one of {', '.join(HELMETS)}")
    base = identity_for(seed, name)
    cycling = helmet == "cycling" and (base % 1000) < CYCLING_HELMET_SHARE * 1000
    return base | RIDER_BIT | (HELMET_BIT if helmet == "full_face" else 0) | (CYCLING_HELMET_BIT if cycling else 0)


def _pick(rng: np.random.Generator, options, p=None):
    return options[int(rng.choice(len(options), p=p))]


def identity(identity: int) -> Identity:
    """The attributes of ``identity`` (an int in [0, 2**34): the low 31 bits are the person,
    RIDER_BIT, HELMET_BIT and CYCLING_HELMET_BIT a rider's), deterministic."""
    if not 0 <= identity < 1 << 34:
        raise ValueError(f"an identity is an int in [0, 2**34), got {identity}")
    rng = np.random.default_rng([identity & PERSON_BITS, 0x5EED])
    child = rng.random() < 0.06
    female = rng.random() < 0.5
    if child:
        build = "child_girl" if female else "child_boy"
        height = float(np.clip(rng.normal(1.28, 0.1), 1.05, 1.49))
    else:
        build = ("female_" if female else "male_") + _pick(rng, ("slim", "average", "heavy"), p=(0.3, 0.5, 0.2))
        mean, sd = (1.635, 0.065) if female else (1.76, 0.07)
        height = float(np.clip(rng.normal(mean, sd), 1.50, 1.95))
    skin = SKIN_RGB[int(rng.integers(len(SKIN_RGB)))]
    if female:
        hair_style = _pick(rng, HAIR_STYLES, p=(0.01, 0.12, 0.25, 0.35, 0.17, 0.10))
    else:
        hair_style = _pick(rng, HAIR_STYLES, p=(0.12, 0.6, 0.2, 0.05, 0.02, 0.01))
    older = rng.random() < 0.15
    hair = (150, 150, 150) if older and not child else HAIR_RGB[int(rng.integers(len(HAIR_RGB) - 2))] if rng.random() < 0.9 else HAIR_RGB[-1]
    beard = (not female) and (not child) and rng.random() < 0.25
    top = _pick(rng, TOPS, p=(0.26, 0.16, 0.17, 0.1, 0.12, 0.09, 0.10) if female else (0.3, 0.2, 0.2, 0.1, 0.12, 0.08, 0.0))
    sleeves = "short" if top == "tshirt" and rng.random() < 0.75 or top == "dress" and rng.random() < 0.5 else "long"
    bottom = _pick(rng, BOTTOMS, p=(0.35, 0.35, 0.12, 0.18) if female else (0.45, 0.42, 0.13, 0.0))
    accessories = tuple(a for a, p in zip(ACCESSORIES, ACCESSORY_P, strict=True) if rng.random() < p)
    if "suitcase" in accessories and "backpack" in accessories:
        accessories = tuple(a for a in accessories if a != "suitcase")
    if identity & RIDER_BIT:
        accessories = tuple(a for a in accessories if a != "suitcase")
    if identity & HELMET_BIT:
        accessories = tuple(a for a in accessories if a != "hat") + ("helmet",)
    elif identity & CYCLING_HELMET_BIT:
        accessories = tuple(a for a in accessories if a != "hat") + ("cycling_helmet",)
    return Identity(
        identity=identity, build=build, height_m=height, skin_rgb=skin, hair_style=hair_style, hair_rgb=hair, beard=beard,
        top=top, top_rgb=CLOTH_RGB[int(rng.integers(len(CLOTH_RGB)))],
        top_pattern=_pick(rng, PATTERNS, p=(0.5, 0.17, 0.12, 0.11, 0.10)),
        top_pattern_rgb=CLOTH_RGB[int(rng.integers(len(CLOTH_RGB)))], sleeves=sleeves, bottom=bottom,
        bottom_rgb=DENIM_RGB[int(rng.integers(len(DENIM_RGB)))] if bottom == "jeans" else CLOTH_RGB[int(rng.integers(len(CLOTH_RGB)))],
        shoes_rgb=SHOE_RGB[int(rng.integers(len(SHOE_RGB)))], accessories=accessories,
        accessory_rgb=CLOTH_RGB[int(rng.integers(len(CLOTH_RGB)))], phone_when_idle=bool(rng.random() < 0.35),
    )

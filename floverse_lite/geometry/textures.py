"""Procedural textures of varied apartments: wood grain, fabric, tiles, plaster; PNG coding for scene folders.

Each function draws one small square image from a numpy Generator and
returns it as (S, S, 3) uint8, grey: a *luminance pattern* in about
[0.5, 1.0] that the renderer multiplies with the part's own colour (pybullet's
TinyRenderer multiplies a texture by the shape's rgbaColor), so one pattern
serves many instances of different colours.

Every image tiles seamlessly: its noise is drawn in the Fourier domain
(periodic by construction) and its stripes, threads and tile grids have a
whole number of periods across the image. Texture coordinates are given by
the simulator (`floverse_lite.sim.simulator`): a box projection of world
metres, one image per `Part.texture_scale` metres. Image row 0 is v = 0.
"""
from __future__ import annotations

import base64

import numpy as np

from .. import validate
from ..errors import SceneError

TEXTURE_SIZE = 64          # pixels per side of every generated texture
MATERIALS = ("wood", "planks", "fabric", "tiles", "plaster", "smooth", "leaves")


def periodic_noise(rng: np.random.Generator, size: int, cutoff: float) -> np.ndarray:
    """(size, size) float64 smooth noise in [0, 1] that tiles seamlessly.

    cutoff: spatial frequency (periods per image side) where the Gaussian low-pass falls to 1/e.
    """
    f = np.fft.fftfreq(size) * size                                  # periods per image, (size,)
    r2 = f[:, None] ** 2 + f[None, :] ** 2
    spec = np.fft.fft2(rng.standard_normal((size, size))) * np.exp(-r2 / cutoff ** 2)
    n = np.fft.ifft2(spec).real
    return (n - n.min()) / max(float(np.ptp(n)), 1e-12)


def wood(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Wood grain: wavy dark lines along u (image columns), with fine fibre noise."""
    rows = np.arange(size)[:, None] / size
    k = int(rng.integers(3, 7))                                       # grain lines per image
    warp = periodic_noise(rng, size, 2.0) * rng.uniform(0.3, 0.8)
    g = 0.5 + 0.5 * np.sin(2 * np.pi * (k * rows + warp))
    fibre = periodic_noise(rng, size, size / 3)
    lum = 0.62 + 0.28 * g ** rng.uniform(1.5, 3.0) + 0.1 * fibre
    return _grey(lum)


def planks(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Floor boards: wood grain in boards across v with dark seams and staggered board ends."""
    base = wood(rng, size)[..., 0] / 255.0
    n = int(rng.choice([2, 4]))                                       # boards per image
    h = size // n
    lum = base.copy()
    for b in range(n):
        lum[b * h:(b + 1) * h] *= rng.uniform(0.85, 1.0)              # each board its own shade
        lum[b * h] *= 0.6                                             # seam between boards
        end = int(rng.integers(size))                                 # one butt joint per board
        lum[b * h:(b + 1) * h, end] *= 0.65
    return _grey(lum)


def fabric(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Woven fabric: crossing threads (a whole number per image) with a soft mottle."""
    m = int(rng.choice([8, 16]))                                      # threads per image
    t = np.arange(size) / size * m * 2 * np.pi
    over = (np.sin(t / 2)[None, :] * np.sin(t / 2)[:, None]) >= 0    # which thread lies on top
    weave = 0.5 + 0.25 * np.where(over, np.sin(t)[None, :], np.sin(t)[:, None])
    mottle = periodic_noise(rng, size, 3.0)
    lum = 0.7 + 0.18 * weave + 0.12 * mottle
    return _grey(lum)


def tiles(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Square tiles, each a little brighter or darker, with dark grout lines."""
    n = int(rng.choice([2, 4]))                                       # tiles per image side
    step = size // n
    shade = rng.uniform(0.86, 1.0, (n, n))
    idx = np.arange(size) // step
    lum = shade[idx[:, None], idx[None, :]] - 0.05 * periodic_noise(rng, size, 6.0)
    grout = (np.arange(size) % step) < max(1, size // 48)
    lum[grout, :] = lum[:, grout] = 0.55
    return _grey(lum)


def plaster(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Plaster or paint: faint blotches and finer grain."""
    lum = 0.86 + 0.09 * periodic_noise(rng, size, 3.0) + 0.05 * periodic_noise(rng, size, size / 4)
    return _grey(lum)


def smooth(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Ceramic, lacquer, plastic and metal: a barely visible sheen."""
    return _grey(0.9 + 0.1 * periodic_noise(rng, size, 2.0))


def leaves(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Foliage: high-contrast blotches."""
    n = periodic_noise(rng, size, size / 6)
    return _grey(0.5 + 0.5 * n ** 0.7)


def make(material: str, rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """The texture of one of `MATERIALS`, (size, size, 3) uint8."""
    if material not in MATERIALS:
        raise validate.unknown_name("material", material, MATERIALS)
    return globals()[material](rng, size)


def _grey(lum: np.ndarray) -> np.ndarray:
    g = np.round(np.clip(lum, 0.0, 1.0) * 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)


# ----------------------------------------------------------------------------- scene folders


def encode_png(image: np.ndarray) -> str:
    """(H, W, 3) uint8 RGB image -> base64 text of a PNG file (how scene.json stores textures)."""
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    if not ok:
        raise ValueError("the texture could not be encoded as PNG")
    return base64.b64encode(buf.tobytes()).decode("ascii")


def decode_png(text: str, where: str) -> np.ndarray:
    """Inverse of `encode_png`; raises SceneError naming `where` for anything that is not a PNG."""
    import cv2

    try:
        data = np.frombuffer(base64.b64decode(text, validate=True), np.uint8)
        img = cv2.imdecode(data, cv2.IMREAD_COLOR) if len(data) else None
    except (ValueError, TypeError) as e:
        raise SceneError(f"{where} is not base64 PNG text ({e}); regenerate the scene") from e
    if img is None:
        raise SceneError(f"{where} is not a readable PNG image; regenerate the scene")
    return np.ascontiguousarray(img[..., ::-1])

"""Procedural textures: deterministic per seed, seamless when tiled, cached as PNG."""

import typing

import cv2
import numpy as np
import pytest

from scenes import textures
from scenes.spec import SceneObject, Texture, Box


def _seam_and_interior(img: np.ndarray, axis: int) -> tuple[float, float]:
    """Mean absolute difference across the wrap-around edge along ``axis``, and the 99th
    percentile of the same between neighbouring interior rows (columns)."""
    a = np.moveaxis(img.astype(np.float64), axis, 0)
    neighbours = np.abs(np.diff(a, axis=0)).reshape(a.shape[0] - 1, -1).mean(axis=1)
    return float(np.abs(a[0] - a[-1]).mean()), float(np.percentile(neighbours, 99))


def test_every_texture_of_the_spec_has_a_generator():
    assert set(typing.get_args(Texture)) == {"none", *textures.KINDS}


@pytest.mark.parametrize("kind", sorted(textures.KINDS))
def test_a_texture_is_the_same_for_the_same_seed_and_differs_for_another(kind):
    a, b, other = textures.generate(kind, seed=3), textures.generate(kind, seed=3), textures.generate(kind, seed=4)
    for name in ("albedo_rgb", "roughness", "height"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.abs(a.albedo_rgb.astype(int) - other.albedo_rgb.astype(int)).mean() > 0.5
    size = textures.KINDS[kind].size_px
    assert a.albedo_rgb.shape == (size, size, 3) and a.albedo_rgb.dtype == np.uint8
    assert a.roughness.shape == a.height.shape == (size, size)


@pytest.mark.parametrize("kind", sorted(textures.KINDS))
def test_a_texture_tiles_without_a_seam(kind):
    maps = textures.generate(kind, seed=1)
    for name in ("albedo_rgb", "roughness", "height"):
        for axis in (0, 1) if textures.KINDS[kind].tiles_vertically else (1,):
            seam, interior = _seam_and_interior(getattr(maps, name), axis)
            assert seam <= interior + 1e-9, f"{kind} {name}: seam {seam:.1f} along axis {axis}, interior p99 {interior:.1f}"


def test_the_seam_check_sees_a_texture_that_does_not_tile():
    cropped = textures.generate("plaster").albedo_rgb[:200, :200]  # a crop of a tileable image does not tile
    seam, interior = _seam_and_interior(cropped, 0)
    assert seam > interior


def test_the_tint_sets_the_colour():
    red = textures.generate("plaster", (200, 40, 40)).albedo_rgb.reshape(-1, 3).mean(axis=0)
    blue = textures.generate("plaster", (40, 40, 200)).albedo_rgb.reshape(-1, 3).mean(axis=0)
    assert red[0] > 150 > red[2] and blue[2] > 150 > blue[0]
    np.testing.assert_allclose(red, (200, 40, 40), atol=12)


def test_texture_files_are_cached_pngs_of_the_generated_maps(tmp_path):
    albedo_path, surface_path = textures.texture_files("brick", (150, 80, 60), seed=2, cache_dir=tmp_path)
    maps = textures.generate("brick", (150, 80, 60), seed=2)
    np.testing.assert_array_equal(cv2.cvtColor(cv2.imread(str(albedo_path)), cv2.COLOR_BGR2RGB), maps.albedo_rgb)
    surface = cv2.imread(str(surface_path))  # BGR: red = roughness, green = height
    np.testing.assert_array_equal(surface[..., 2], maps.roughness)
    np.testing.assert_array_equal(surface[..., 1], maps.height)
    mtime = albedo_path.stat().st_mtime_ns
    assert textures.texture_files("brick", (150, 80, 60), seed=2, cache_dir=tmp_path) == (albedo_path, surface_path)
    assert albedo_path.stat().st_mtime_ns == mtime  # made once
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([albedo_path.name, surface_path.name])  # no temporaries left


def test_tile_size_is_metric_and_scales():
    assert textures.uv_tile_m("paving") == (2.0, 2.0)
    assert textures.uv_tile_m("brick", 2.0) == (3.6, 4.8)


def test_an_unknown_texture_is_refused_with_the_known_ones():
    with pytest.raises(KeyError, match="asphalt"):
        textures.generate("marble")
    with pytest.raises(ValueError):
        SceneObject(name="x", shape=Box(size_m=(1, 1, 1)), class_name="other", texture="marble")


def test_the_night_facade_lights_some_panes_and_its_storeys_differ():
    n, size = textures.NIGHT_FACADE_BAYS, textures.NIGHT_FACADE_SIZE_PX
    bay = size // n
    for seed in range(4):
        albedo = textures.generate("night_facade", seed=seed).albedo_rgb.astype(float) / 255
        # Each pane's centre (two panes a bay, above the spandrel): lit or dark.
        rows = [int((k + 0.4) * bay) for k in range(n)]
        cols = [int(k * bay / 2 + bay / 4) for k in range(2 * n)]
        lit = albedo[np.ix_(rows, cols)].mean(axis=2) > 0.3
        assert 0.08 < lit.mean() < 0.5, (seed, lit.mean())
        assert len({tuple(r) for r in lit}) > n // 2  # storeys differ: the pattern does not repeat bay by bay
        assert albedo[~np.isin(np.arange(size), rows)].mean() < 0.2  # the rest of the wall is dark

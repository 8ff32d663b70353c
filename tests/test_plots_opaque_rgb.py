"""The opaque figure's RGB channels (``fto_fmi.plots_png.opaque_rgb``, read a 32-bit word a pixel): the
very bytes of ``rgba[..., :3]``, and None as soon as one pixel is not opaque."""

from __future__ import annotations

import numpy as np
import pytest

from fto_fmi.plots_png import opaque_rgb, png_bytes


def _canvas(h: int = 37, w: int = 53, seed: int = 0) -> np.ndarray:
    rgba = np.random.default_rng(seed).integers(0, 256, (h, w, 4), dtype=np.uint8)
    rgba[..., 3] = 255
    return rgba


@pytest.mark.parametrize("shape", [(1, 1), (37, 53), (704, 1320)])
def test_the_rgb_of_an_opaque_canvas_is_its_first_three_channels(shape: tuple[int, int]) -> None:
    rgba = _canvas(*shape)
    rgb = opaque_rgb(rgba)
    assert rgb is not None and rgb.flags.c_contiguous and np.array_equal(rgb, rgba[..., :3])
    assert png_bytes(rgb, 110) == png_bytes(rgba[..., :3], 110)  # the file as before


@pytest.mark.parametrize("alpha", [0, 128, 254])
def test_one_pixel_not_opaque_keeps_the_alpha(alpha: int) -> None:
    rgba = _canvas()
    rgba[36, 52, 3] = alpha  # the last pixel
    assert opaque_rgb(rgba) is None
    rgba[36, 52, 3], rgba[0, 0, 3] = 255, alpha  # the first
    assert opaque_rgb(rgba) is None


def test_a_strided_canvas_takes_the_plain_path() -> None:
    rgba = _canvas()[:, ::2]
    rgb = opaque_rgb(rgba)
    assert rgb is not None and np.array_equal(rgb, rgba[..., :3])
    rgba = rgba.copy()
    rgba[3, 4, 3] = 7
    assert opaque_rgb(rgba[:, ::1][:, ::-1]) is None


def test_other_arrays_are_one_line_errors() -> None:
    with pytest.raises(ValueError, match=r"\[h, w, 4\] uint8"):
        opaque_rgb(np.zeros((4, 4, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"\[h, w, 4\] uint8"):
        opaque_rgb(np.zeros((4, 4, 4), dtype=np.uint16))

"""Print output: CMYK conversions, ICC conversion, print passes, DPI-tagged files, clamp rectangle."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from PIL import Image, ImageCms

from fabsim.sim.errors import InputError
from fabsim.sim.pattern_image import cmyk_to_rgb, draw_clamp_rectangle, rgb_to_cmyk, rgb_to_cmyk_icc, split_print_passes, write_pattern_png, write_pattern_tiff_cmyk

# --------------------------------------------------------------- test ICC profile
# No CMYK profile ships with the machine, so the test writes a minimal ICC v2
# printer profile (Lab PCS, lut16 A2B0/B2A0) whose device is textbook CMYK over
# sRGB. LittleCMS then does the real work: if rgb_to_cmyk_icc did not go
# through the profile, the checks against the textbook formula would not hold.
_M = np.array([[0.4360747, 0.3850649, 0.1430804],
               [0.2225045, 0.7168786, 0.0606169],
               [0.0139322, 0.0971045, 0.7141733]])  # linear sRGB -> XYZ (D50, Bradford)
_WP = np.array([0.9642, 1.0, 0.8249])


def _s15(x):
    return struct.pack(">i", int(round(x * 65536)))


def _lab(rgb):
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    xyz = lin @ _M.T / _WP
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1)


def _rgb(lab):
    fy = (lab[..., 0] + 16) / 116
    f = np.stack([fy + lab[..., 1] / 500, fy, fy - lab[..., 2] / 200], -1)
    xyz = np.where(f > 6 / 29, f ** 3, 3 * (6 / 29) ** 2 * (f - 4 / 29)) * _WP
    lin = np.clip(xyz @ np.linalg.inv(_M).T, 0, 1)
    return np.where(lin <= 0.0031308, lin * 12.92, 1.055 * lin ** (1 / 2.4) - 0.055)


def _lut16(nin, nout, grid, clut):
    body = b"mft2" + b"\0" * 4 + bytes([nin, nout, grid, 0])
    body += b"".join(_s15(x) for x in np.eye(3).ravel())
    body += struct.pack(">HH", 2, 2)
    body += struct.pack(">" + "H" * (2 * nin), *([0, 65535] * nin))
    body += np.round(np.clip(clut, 0, 65535)).astype(">u2").tobytes()
    body += struct.pack(">" + "H" * (2 * nout), *([0, 65535] * nout))
    return body


def naive_cmyk_profile(grid_a2b=9, grid_b2a=17) -> bytes:
    """ICC v2 CMYK printer profile (Lab PCS) whose device is textbook CMYK over sRGB."""
    t = np.linspace(0, 1, grid_a2b)
    cmyk = np.stack(np.meshgrid(t, t, t, t, indexing="ij"), -1).reshape(-1, 4)
    lab = _lab(_ref_cmyk_to_rgb(cmyk))
    a2b = np.stack([lab[:, 0] * 652.80, (lab[:, 1] + 128) * 256, (lab[:, 2] + 128) * 256], -1)
    t = np.linspace(0, 1, grid_b2a) * 65535
    enc = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)
    lab = np.stack([enc[:, 0] / 652.80, enc[:, 1] / 256 - 128, enc[:, 2] / 256 - 128], -1)
    b2a = _ref_rgb_to_cmyk(_rgb(lab)) * 65535
    desc_txt = b"fabsim test naive CMYK\0"
    tags = {
        b"desc": b"desc\0\0\0\0" + struct.pack(">I", len(desc_txt)) + desc_txt + b"\0" * 8 + b"\0\0\0" + b"\0" * 67,
        b"wtpt": b"XYZ \0\0\0\0" + b"".join(_s15(x) for x in _WP),
        b"cprt": b"text\0\0\0\0" + b"CC0\0",
        b"A2B0": _lut16(4, 3, grid_a2b, a2b),
        b"B2A0": _lut16(3, 4, grid_b2a, b2a),
    }
    offset = 128 + 4 + 12 * len(tags)
    table, data = b"", b""
    for sig, body in tags.items():
        while (offset + len(data)) % 4:
            data += b"\0"
        table += sig + struct.pack(">II", offset + len(data), len(body))
        data += body
    while len(data) % 4:
        data += b"\0"
    size = offset + len(data)
    header = struct.pack(">I", size) + b"\0" * 4 + struct.pack(">I", 0x02100000) + b"prtrCMYKLab "
    header += struct.pack(">6H", 2026, 1, 1, 0, 0, 0) + b"acsp" + b"\0" * 24 + struct.pack(">I", 0)
    header += b"".join(_s15(x) for x in _WP) + b"\0" * 4
    header += b"\0" * (128 - len(header))
    return header + struct.pack(">I", len(tags)) + table + data


def _ref_rgb_to_cmyk(rgb):
    """Textbook formula, written out per channel (independent of the module)."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    k = 1 - np.maximum(np.maximum(r, g), b)
    d = np.where(1 - k > 0, 1 - k, 1.0)
    c, m, y = (1 - r - k) / d, (1 - g - k) / d, (1 - b - k) / d
    out = np.stack([c, m, y, k], -1)
    out[..., :3] *= (1 - k > 0)[..., None]
    return np.clip(out, 0, 1)


def _ref_cmyk_to_rgb(cmyk):
    return np.stack([(1 - cmyk[..., i]) * (1 - cmyk[..., 3]) for i in range(3)], -1)


@pytest.fixture(scope="module")
def cmyk_icc(tmp_path_factory):
    p = tmp_path_factory.mktemp("icc") / "naive_cmyk.icc"
    p.write_bytes(naive_cmyk_profile())
    return p


# --------------------------------------------------------------- tests


def test_plain_cmyk_known_values_and_round_trip():
    rgb = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [0, 0, 0], [0.5, 0.5, 0.5], [0.8, 0.6, 0.2]])
    expect = np.array([[0, 1, 1, 0], [1, 0, 1, 0], [1, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0.5],
                       [0, 0.25, 0.75, 0.2]])
    np.testing.assert_allclose(rgb_to_cmyk(rgb), expect, atol=1e-12)
    rng = np.random.default_rng(0)
    x = rng.random((50, 40, 3))
    c = rgb_to_cmyk(x)
    assert c.shape == (50, 40, 4) and c.min() >= 0 and c.max() <= 1
    np.testing.assert_allclose(c, _ref_rgb_to_cmyk(x), atol=1e-12)
    np.testing.assert_allclose(cmyk_to_rgb(c), x, atol=1e-12)


def test_icc_conversion_follows_the_profile(cmyk_icc):
    rgb = np.array([[[255, 0, 0], [255, 255, 255], [0, 0, 0], [128, 128, 128]]], np.uint8)
    out = rgb_to_cmyk_icc(rgb, cmyk_icc)
    assert out.shape == (1, 4, 4) and out.dtype == np.uint8
    red, white, black, grey = out[0].astype(int)
    assert red[0] < 30 and red[1] > 200 and red[2] > 200 and red[3] < 30
    assert white.max() <= 5
    assert black[3] >= 250
    assert abs(grey[3] - 127) <= 10 and grey[:3].max() <= 10
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (32, 32, 3)).astype(np.uint8)
    back = _ref_cmyk_to_rgb(rgb_to_cmyk_icc(img, cmyk_icc) / 255.0) * 255.0
    err = np.abs(back - img)
    assert np.percentile(err, 95) < 15 and err.mean() < 5


def test_icc_bad_profiles(tmp_path):
    srgb = tmp_path / "srgb.icc"
    srgb.write_bytes(ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes())
    rgb = np.zeros((2, 2, 3), np.uint8)
    with pytest.raises(InputError, match="srgb.icc.*CMYK"):
        rgb_to_cmyk_icc(rgb, srgb)
    junk = tmp_path / "junk.icc"
    junk.write_bytes(b"definitely not a profile" * 10)
    with pytest.raises(InputError, match="junk.icc"):
        rgb_to_cmyk_icc(rgb, junk)
    with pytest.raises(InputError, match="absent.icc"):
        rgb_to_cmyk_icc(rgb, tmp_path / "absent.icc")


def test_split_print_passes_sum_and_range():
    rng = np.random.default_rng(2)
    c = rng.random((20, 30, 4)) * 2.7  # up to 2.7x ink after the area-ratio scaling
    passes = split_print_passes(c)
    assert len(passes) == 3
    for p in passes:
        assert p.shape == c.shape and p.min() >= 0 and p.max() <= 1
    np.testing.assert_allclose(np.sum(passes, axis=0), c, atol=1e-12)
    # later passes only where earlier ones are full
    assert np.all(passes[1][passes[0] < 1] == 0)
    one = split_print_passes(np.full((3, 3, 4), 0.4))
    assert len(one) == 1
    assert len(split_print_passes(np.zeros((2, 2, 4)))) == 1
    exact = split_print_passes(np.full((1, 1, 4), 2.0))
    assert len(exact) == 2 and np.all(exact[1] == 1)
    with pytest.raises(ValueError):
        split_print_passes(np.full((1, 1, 4), -0.1))


def test_png_and_tiff_carry_dpi(tmp_path):
    rgb = np.random.default_rng(3).integers(0, 256, (120, 80, 3)).astype(np.uint8)
    write_pattern_png(tmp_path / "p.png", rgb, 300)
    with Image.open(tmp_path / "p.png") as im:
        assert im.size == (80, 120) and im.mode == "RGB"
        assert im.info["dpi"] == pytest.approx((300, 300), abs=0.01)
        np.testing.assert_array_equal(np.asarray(im), rgb)
    # pHYs chunk itself: pixels per metre, unit 1
    data = (tmp_path / "p.png").read_bytes()
    i = data.index(b"pHYs")
    ppm_x, ppm_y, unit = struct.unpack(">IIB", data[i + 4:i + 13])
    assert unit == 1 and ppm_x == ppm_y == round(300 / 0.0254)
    cmyk = np.random.default_rng(4).integers(0, 256, (50, 60, 4)).astype(np.uint8)
    write_pattern_tiff_cmyk(tmp_path / "p.tif", cmyk, 600)
    with Image.open(tmp_path / "p.tif") as im:
        assert im.mode == "CMYK" and im.size == (60, 50)
        assert tuple(float(d) for d in im.info["dpi"]) == pytest.approx((600, 600))
        np.testing.assert_array_equal(np.asarray(im), cmyk)


def test_clamp_rectangle():
    img = np.full((50, 60, 3), 255, np.uint8)
    out = draw_clamp_rectangle(img, (10, 5, 40, 45), 3)
    assert img.min() == 255  # input untouched
    black = np.all(out == 0, axis=2)
    expect = np.zeros((50, 60), bool)
    expect[5:45, 10:40] = True
    expect[8:42, 13:37] = False
    np.testing.assert_array_equal(black, expect)
    cmyk = draw_clamp_rectangle(np.zeros((20, 20, 4)), (0, 0, 20, 20), 1)
    assert np.all(cmyk[0, :, 3] == 1.0) and np.all(cmyk[0, :, :3] == 0) and cmyk[10, 10, 3] == 0

import cv2
import numpy as np
import pytest

from models.preprocess import COMMA_RGB, UDACITY_YUV, decode_jpeg, is_udacity, preprocess, read_image, udacity_yuv
from tests.conftest import KERAS_REFERENCE, UDACITY, need


def test_udacity_spec_shapes_and_range():
    frame = np.random.default_rng(0).integers(0, 256, (160, 320, 3), dtype=np.uint8)
    x = preprocess(frame, UDACITY_YUV)
    assert x.shape == (66, 200, 3) and x.dtype == np.float32
    assert 0 <= x.min() and x.max() <= 255


def test_crop_then_resize_then_yuv():
    frame = np.zeros((160, 320, 3), dtype=np.uint8)
    frame[:60] = 255  # the sky rows are cropped away
    frame[-25:] = 255  # and so is the bonnet
    x = preprocess(frame, UDACITY_YUV)
    assert np.all(x[..., 0] == 0) and np.all(x[..., 1:] == 128)  # black in YUV


def test_a_crop_from_above_the_horizon_sees_the_rows_the_paper_crops_and_keeps_the_input_size():
    frame = np.zeros((160, 320, 3), dtype=np.uint8)
    frame[40:60] = 255  # a road climbing a hill, above the horizon (row 59.5)
    tall = udacity_yuv(40)
    assert udacity_yuv() is UDACITY_YUV and tall["rows"] == [40, -25] and is_udacity(tall)
    assert not is_udacity(COMMA_RGB)
    assert np.all(preprocess(frame, UDACITY_YUV)[..., 0] == 0)  # the paper's crop does not see it
    x = preprocess(frame, tall)
    assert x.shape == (66, 200, 3) and x[:10, :, 0].min() > 200 and x[-10:, :, 0].max() == 0
    for bad in (-1, 61, 100):
        with pytest.raises(ValueError, match="crop-top"):
            udacity_yuv(bad)


def test_clahe_stretches_the_road_in_a_shadow_and_leaves_the_colour():
    rng = np.random.default_rng(0)
    frame = np.clip(150 + rng.normal(0, 12, (160, 320, 1)), 0, 255).repeat(3, 2).astype(np.uint8)  # textured asphalt
    frame[:, :160] = (frame[:, :160] * 0.3).astype(np.uint8)  # its left half in a shadow
    spec = udacity_yuv(clahe=True)
    assert spec["name"] == "udacity_yuv_clahe" and is_udacity(spec) and spec["rows"] == UDACITY_YUV["rows"]
    assert udacity_yuv(40, clahe=True)["name"] == "udacity_yuv_top40_clahe"
    plain, equalised = preprocess(frame, UDACITY_YUV), preprocess(frame, spec)
    shade, lit = (slice(0, 90), slice(110, 200))  # input columns (x 160 of 320 -> 100)
    texture = lambda x, cols: float(x[:, cols, 0].std())  # noqa: E731
    assert texture(equalised, shade) > 2 * texture(plain, shade)  # the shadowed road's texture (its edges) stretched
    assert equalised[:, shade, 0].mean() > plain[:, shade, 0].mean() + 10  # and lifted
    np.testing.assert_array_equal(equalised[..., 1:], plain[..., 1:])  # U and V untouched
    # a lower contrast limit: its own spec (the limit stored, so the server equalises alike), a gentler stretch
    gentle = udacity_yuv(clahe=1.5)
    assert gentle["name"] == "udacity_yuv_clahe1.5" and gentle["clahe_clip"] == 1.5 and udacity_yuv(clahe=3.0) == spec
    softer = preprocess(frame, gentle)
    assert texture(plain, shade) < texture(softer, shade) < texture(equalised, shade)
    for bad in (0.5, 100):
        with pytest.raises(ValueError, match="contrast limit"):
            udacity_yuv(clahe=bad)
    assert preprocess(frame, spec).dtype == np.float32 and preprocess(frame, spec, np.uint8).dtype == np.uint8


def test_comma_spec():
    x = preprocess(np.full((160, 320, 3), 7, dtype=np.uint8), COMMA_RGB)
    assert x.shape == (80, 120, 3) and np.all(x == 7)


def test_wrong_frame_size_is_an_error():
    with pytest.raises(ValueError, match="160x320"):
        preprocess(np.zeros((100, 320, 3), dtype=np.uint8))


def test_decode_rejects_non_images():
    with pytest.raises(ValueError):
        decode_jpeg(b"not a jpeg")
    with pytest.raises(ValueError):
        decode_jpeg(b"")
    ok, buf = cv2.imencode(".jpg", np.zeros((160, 320, 3), dtype=np.uint8))
    assert decode_jpeg(buf.tobytes()).shape == (160, 320, 3)


def test_matches_the_keras_reference_inputs():
    ref = np.load(need(KERAS_REFERENCE))
    for name, expected in zip(ref["image_names"], ref["inputs_yuv_hwc"]):
        x = preprocess(read_image(need(UDACITY / "lake_curves" / "IMG" / str(name))))
        # the same libjpeg decodes the same bytes; allow a little for a different decoder build
        assert np.abs(x - expected).max() <= 2.0
        assert np.abs(x - expected).mean() <= 0.05


def test_jpeg_size_reads_the_header_only():
    from models.preprocess import jpeg_size

    ok, buf = cv2.imencode(".jpg", np.zeros((160, 320, 3), dtype=np.uint8))
    data = buf.tobytes()
    assert jpeg_size(data) == (320, 160)
    with pytest.raises(ValueError, match="truncated"):
        jpeg_size(data[: len(data) // 2])
    with pytest.raises(ValueError, match="not a JPEG"):
        jpeg_size(b"\x89PNG\r\n")
    # a 200-byte file that declares 65000 x 65000: known huge without decoding a pixel
    huge = bytearray(data)
    i = huge.index(b"\xff\xc0")
    huge[i + 5:i + 9] = (65000).to_bytes(2, "big") * 2
    assert jpeg_size(bytes(huge[:200]) + b"\xff\xd9") == (65000, 65000)

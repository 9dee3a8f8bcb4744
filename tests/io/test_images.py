import cv2
import numpy as np
import pytest

from omnivo.errors import InputError, SequenceError
from omnivo.io.images import image_size, read_rgb, write_rgb


@pytest.fixture
def rng():
    return np.random.default_rng(1)


def encode(path, img, params=()):
    ok, buf = cv2.imencode(path.suffix, img, list(params))
    assert ok
    path.write_bytes(buf.tobytes())
    return path


class TestImageSize:
    @pytest.mark.parametrize("shape", [(7, 13, 3), (32, 64), (1, 1, 3)])
    @pytest.mark.parametrize(
        "suffix, params",
        [(".png", ()), (".jpg", ()), (".jpg", (cv2.IMWRITE_JPEG_PROGRESSIVE, 1))],
    )
    def test_matches_decoded_shape(self, tmp_path, rng, shape, suffix, params):
        path = encode(tmp_path / f"a{suffix}", rng.integers(0, 256, shape, dtype=np.uint8), params)
        h, w = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).shape[:2]
        assert image_size(path) == (w, h) == (shape[1], shape[0])

    def test_not_an_image(self, tmp_path):
        path = tmp_path / "x.png"
        path.write_bytes(b"hello world, not a png")
        with pytest.raises(SequenceError, match="not a PNG or JPEG") as e:
            image_size(path)
        assert str(path) in str(e.value)

    def test_truncated_header(self, tmp_path, rng):
        path = encode(tmp_path / "a.png", rng.integers(0, 256, (4, 8, 3), dtype=np.uint8))
        path.write_bytes(path.read_bytes()[:12])
        with pytest.raises(SequenceError, match="truncated"):
            image_size(path)

    def test_missing_file(self, tmp_path):
        with pytest.raises(SequenceError, match="cannot read image"):
            image_size(tmp_path / "none.png")


class TestReadRgb:
    def test_png_round_trip_is_exact(self, tmp_path, rng):
        img = rng.integers(0, 256, (6, 12, 3), dtype=np.uint8)
        write_rgb(tmp_path / "a.png", img)
        out = read_rgb(tmp_path / "a.png")
        assert out.dtype == np.uint8 and np.array_equal(out, img)

    def test_channel_order_is_rgb(self, tmp_path):
        bgr = np.zeros((2, 4, 3), np.uint8)
        bgr[..., 2] = 255  # red in OpenCV's BGR order
        out = read_rgb(encode(tmp_path / "red.png", bgr))
        assert out[0, 0].tolist() == [255, 0, 0]

    def test_grey_is_expanded(self, tmp_path, rng):
        grey = rng.integers(0, 256, (5, 10), dtype=np.uint8)
        out = read_rgb(encode(tmp_path / "g.png", grey))
        assert out.shape == (5, 10, 3)
        for c in range(3):
            assert np.array_equal(out[..., c], grey)

    def test_opaque_rgba_drops_alpha(self, tmp_path, rng):
        bgra = rng.integers(0, 256, (3, 6, 4), dtype=np.uint8)
        bgra[..., 3] = 255
        out = read_rgb(encode(tmp_path / "a.png", bgra))
        assert np.array_equal(out, bgra[..., 2::-1])

    def test_transparent_rgba_is_refused(self, tmp_path, rng):
        bgra = rng.integers(0, 256, (3, 6, 4), dtype=np.uint8)
        bgra[0, 0, 3] = 10
        path = encode(tmp_path / "a.png", bgra)
        with pytest.raises(SequenceError, match="transparent") as e:
            read_rgb(path)
        assert str(path) in str(e.value)

    def test_16_bit_is_refused(self, tmp_path):
        path = encode(tmp_path / "deep.png", np.full((4, 8, 3), 4000, np.uint16))
        with pytest.raises(SequenceError, match="16-bit") as e:
            read_rgb(path)
        assert str(path) in str(e.value)

    @pytest.mark.parametrize("suffix", [".png", ".jpg"])
    def test_truncated_file(self, tmp_path, rng, suffix):
        path = encode(tmp_path / f"cut{suffix}", rng.integers(0, 256, (64, 128, 3), dtype=np.uint8))
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
        with pytest.raises(SequenceError, match="truncated") as e:
            read_rgb(path)
        assert str(path) in str(e.value)

    def test_corrupt_body(self, tmp_path, rng):
        path = encode(tmp_path / "bad.png", rng.integers(0, 256, (16, 32, 3), dtype=np.uint8))
        data = bytearray(path.read_bytes())
        data[40:60] = bytes(20)  # inside the compressed data, end marker intact
        path.write_bytes(bytes(data))
        with pytest.raises(SequenceError, match="corrupt") as e:
            read_rgb(path)
        assert str(path) in str(e.value)

    def test_missing_file(self, tmp_path):
        with pytest.raises(SequenceError, match="cannot read image"):
            read_rgb(tmp_path / "none.png")


class TestWriteRgb:
    def test_same_pixels_same_bytes(self, tmp_path, rng):
        img = rng.integers(0, 256, (8, 16, 3), dtype=np.uint8)
        write_rgb(tmp_path / "a.png", img)
        write_rgb(tmp_path / "b.png", img.copy())
        assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()

    def test_jpeg_is_close(self, tmp_path):
        img = np.full((16, 32, 3), (200, 100, 50), np.uint8)
        write_rgb(tmp_path / "a.jpg", img)
        assert np.abs(read_rgb(tmp_path / "a.jpg").astype(int) - img).max() <= 3

    @pytest.mark.parametrize(
        "img, name, problem",
        [
            (np.zeros((4, 8, 3), np.float32), "a.png", "uint8"),
            (np.zeros((4, 8, 2), np.uint8), "a.png", "shape"),
            (np.zeros((4, 8, 3), np.uint8), "a.bmp", ".png"),
        ],
    )
    def test_bad_input(self, tmp_path, img, name, problem):
        with pytest.raises(InputError, match=problem):
            write_rgb(tmp_path / name, img)

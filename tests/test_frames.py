"""crowdheads.frames: image folders, globs and videos, read lazily, undistorted if needed."""

import pickle

import cv2
import numpy as np
import pytest

from crowdheads.frames import (FrameError, ImageSequence, VideoSource, image_size, list_images,
                               open_frames, open_rig, read_rig_frame)

W, H = 64, 48


def frame_image(i: int, w: int = W, h: int = H) -> np.ndarray:
    """RGB frame whose content encodes ``i`` (red channel = 10 i, a moving bar in green)."""
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = 10 * i
    img[:, (5 * i) % w, 1] = 255
    img[..., 2] = np.arange(w, dtype=np.uint8)[None, :] * 2
    return img


def write_folder(folder, n=4, ext=".png", w=W, h=H, names=None):
    folder.mkdir(parents=True, exist_ok=True)
    names = names or [f"f{i:03d}{ext}" for i in range(n)]
    for i, name in enumerate(names):
        assert cv2.imwrite(str(folder / name), cv2.cvtColor(frame_image(i, w, h), cv2.COLOR_RGB2BGR))
    return folder


def write_video(path, n=6, w=W, h=H, value=lambda i: 40 * i):
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (w, h))
    assert vw.isOpened(), "MJPG .avi writer not available in this OpenCV"
    for i in range(n):
        vw.write(np.full((h, w, 3), value(i), np.uint8))
    vw.release()
    return path


class TestListImages:
    def test_natural_order_and_extension_filter(self, tmp_path):
        for name in ["f10.png", "f2.png", "f1.jpg", "notes.txt", "f3.PNG"]:
            (tmp_path / name).write_bytes(b"x")
        names = [p.name for p in list_images(tmp_path)]
        assert names == ["f1.jpg", "f2.png", "f3.PNG", "f10.png"]

    def test_glob(self, tmp_path):
        write_folder(tmp_path / "a", n=3)
        (tmp_path / "a" / "other.jpg").write_bytes(b"x")
        paths = list_images(str(tmp_path / "a" / "f*.png"))
        assert [p.name for p in paths] == ["f000.png", "f001.png", "f002.png"]

    def test_empty_glob_and_missing_folder(self, tmp_path):
        with pytest.raises(FrameError, match="no files match"):
            list_images(str(tmp_path / "*.png"))
        with pytest.raises(FrameError, match="is not a folder"):
            list_images(tmp_path / "nope")
        (tmp_path / "empty").mkdir()
        with pytest.raises(FrameError, match="has no images"):
            list_images(tmp_path / "empty")


class TestImageSize:
    @pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif"])
    def test_header_matches_decoded_shape(self, tmp_path, ext):
        p = tmp_path / f"img{ext}"
        assert cv2.imwrite(str(p), np.zeros((37, 53, 3), np.uint8))
        assert image_size(p) == (53, 37)
        assert cv2.imread(str(p)).shape[:2] == (37, 53)

    def test_grayscale_png(self, tmp_path):
        p = tmp_path / "g.png"
        cv2.imwrite(str(p), np.zeros((7, 11), np.uint8))
        assert image_size(p) == (11, 7)

    def test_garbage_and_missing(self, tmp_path):
        p = tmp_path / "bad.png"
        p.write_bytes(b"this is not an image")
        with pytest.raises(FrameError, match="not a readable image"):
            image_size(p)
        with pytest.raises(FrameError, match="does not exist"):
            image_size(tmp_path / "missing.png")


class TestImageSequence:
    def test_len_size_read_rgb(self, tmp_path):
        src = open_frames(write_folder(tmp_path / "cam", n=4))
        assert isinstance(src, ImageSequence)
        assert len(src) == 4 and src.size == (W, H)
        for i in (3, 0, 2):
            img = src.read(i)
            assert img.dtype == np.uint8 and img.shape == (H, W, 3)
            np.testing.assert_array_equal(img, frame_image(i))  # PNG is lossless, RGB order

    def test_open_is_lazy(self, tmp_path, monkeypatch):
        folder = write_folder(tmp_path / "cam", n=4)
        calls = []
        real = cv2.imread
        monkeypatch.setattr(cv2, "imread", lambda *a, **k: calls.append(a) or real(*a, **k))
        src = open_frames(folder)
        _ = len(src), src.size
        assert calls == []  # listing and header only
        src.read(1)
        assert len(calls) == 1

    def test_out_of_range_names_camera_and_count(self, tmp_path):
        src = open_frames(write_folder(tmp_path / "cam", n=4), camera_id="left")
        with pytest.raises(FrameError, match=r"camera 'left': frame 4 is out of range.*4 frames"):
            src.read(4)
        with pytest.raises(FrameError):
            src.read(-1)

    def test_missing_file_names_camera_index_and_file(self, tmp_path):
        folder = write_folder(tmp_path / "cam", n=4)
        src = open_frames(folder, camera_id="right")
        (folder / "f002.png").unlink()
        with pytest.raises(FrameError) as e:
            src.read(2)
        msg = str(e.value)
        assert "camera 'right'" in msg and "frame 2" in msg and "f002.png" in msg

    def test_frame_of_other_size(self, tmp_path):
        folder = write_folder(tmp_path / "cam", n=3)
        cv2.imwrite(str(folder / "f001.png"), np.zeros((H + 2, W, 3), np.uint8))
        src = open_frames(folder, camera_id="c")
        with pytest.raises(FrameError, match=r"frame 1 .*64x50, expected 64x48"):
            src.read(1)
        with pytest.raises(FrameError, match=r"frame 1 .*64x50, but frame 0"):
            src.verify()

    def test_verify_finds_corrupt_header(self, tmp_path):
        folder = write_folder(tmp_path / "cam", n=3)
        (folder / "f001.png").write_bytes(b"\x89PNG broken")
        with pytest.raises(FrameError, match="frame 1"):
            open_frames(folder).verify()

    def test_single_image_file(self, tmp_path):
        folder = write_folder(tmp_path / "cam", n=1)
        src = open_frames(folder / "f000.png")
        assert len(src) == 1 and src.read(0).shape == (H, W, 3)

    def test_pickle_roundtrip(self, tmp_path):
        src = open_frames(write_folder(tmp_path / "cam", n=3))
        src2 = pickle.loads(pickle.dumps(src))
        np.testing.assert_array_equal(src2.read(2), src.read(2))

    def test_missing_path(self, tmp_path):
        with pytest.raises(FrameError, match=r"camera 'x': .*nope does not exist"):
            open_frames(tmp_path / "nope", camera_id="x")


class TestVideoSource:
    @pytest.fixture(scope="class")
    def video(self, tmp_path_factory):
        return write_video(tmp_path_factory.mktemp("vid") / "v.avi", n=30, value=lambda i: 8 * i)

    def test_count_size(self, video):
        src = open_frames(video, camera_id="v")
        assert isinstance(src, VideoSource)
        assert len(src) == 30 and src.size == (W, H)

    def test_sequential_and_random_access(self, video):
        src = open_frames(video)
        # sequential, short forward jump (grab), long forward jump (seek), backwards (seek)
        for i in [0, 1, 2, 5, 27, 3, 4, 29, 10]:
            img = src.read(i)
            assert img.shape == (H, W, 3) and img.dtype == np.uint8
            assert abs(float(img.mean()) - 8 * i) < 3, (i, img.mean())  # MJPG is lossy

    def test_pickle_and_close(self, video):
        src = open_frames(video)
        src.read(3)
        src2 = pickle.loads(pickle.dumps(src))
        assert abs(float(src2.read(7).mean()) - 56) < 3
        src.close()
        assert abs(float(src.read(8).mean()) - 64) < 3  # reopens after close

    def test_not_a_video(self, tmp_path):
        p = tmp_path / "x.mp4"
        p.write_bytes(b"no video here")
        with pytest.raises(FrameError, match=r"camera 'c': cannot open video"):
            open_frames(p, camera_id="c")


def _distort(xy, K, d):
    """OpenCV's distortion model by hand: undistorted pixel -> distorted pixel."""
    k1, k2, p1, p2, k3 = d
    x = (xy[0] - K[0, 2]) / K[0, 0]
    y = (xy[1] - K[1, 2]) / K[1, 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.array([K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]])


class _Spec:
    def __init__(self, id, frames, K, distortion):
        self.id, self.frames, self.K, self.distortion = id, frames, K, distortion


class TestUndistortion:
    def test_dot_moves_to_its_undistorted_position(self, tmp_path):
        w, h = 160, 120
        K = np.array([[120.0, 0, 79.5], [0, 120.0, 59.5], [0, 0, 1]])
        d = np.array([-0.25, 0.05, 0.002, -0.001, 0.0])
        targets = [np.array([20.0, 15.0]), np.array([140.0, 100.0]), np.array([30.0, 95.0])]
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
        img = np.zeros((h, w), np.float64)
        for t in targets:  # a Gaussian blob at the *distorted* position of each target
            c = _distort(t, K, d)
            img += 255 * np.exp(-((xx - c[0]) ** 2 + (yy - c[1]) ** 2) / (2 * 1.5 ** 2))
        folder = tmp_path / "cam"
        folder.mkdir()
        cv2.imwrite(str(folder / "f0.png"), np.clip(img, 0, 255).astype(np.uint8))
        src = open_frames(_Spec("c", folder, K, d))
        assert src.undistorts
        out = src.read(0)[..., 0].astype(np.float64)
        for t in targets:
            x0, y0 = int(round(t[0])), int(round(t[1]))
            win = out[y0 - 5:y0 + 6, x0 - 5:x0 + 6]
            assert win.max() > 100
            cy, cx = np.mgrid[y0 - 5:y0 + 6, x0 - 5:x0 + 6]
            centroid = np.array([(win * cx).sum(), (win * cy).sum()]) / win.sum()
            assert np.linalg.norm(centroid - t) < 0.3, (t, centroid)

    def test_maps_cached_and_zero_distortion_is_identity(self, tmp_path):
        folder = write_folder(tmp_path / "cam", n=2)
        K = np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]])
        src = open_frames(_Spec("c", folder, K, np.array([0.1, 0, 0, 0, 0])))
        src.read(0)
        maps = src._maps
        src.read(1)
        assert src._maps is maps
        plain = open_frames(_Spec("c", folder, K, np.zeros(5)))
        assert not plain.undistorts
        np.testing.assert_array_equal(plain.read(1), frame_image(1))


class TestReadRigFrame:
    def test_dict_per_camera_in_scene_order(self, tmp_path):
        class S:  # the two attributes read_rig_frame / open_rig use
            cameras = [_Spec(c, write_folder(tmp_path / c, n=3), None, None) for c in ("b", "a", "c")]
        scene = S()
        frames = read_rig_frame(scene, 2)
        assert list(frames) == ["b", "a", "c"]
        for img in frames.values():
            np.testing.assert_array_equal(img, frame_image(2))
        srcs = open_rig(scene)
        again = read_rig_frame(scene, 1, sources=srcs)
        np.testing.assert_array_equal(again["a"], frame_image(1))

    def test_missing_frame_names_camera(self, tmp_path):
        class S:
            cameras = [_Spec(c, write_folder(tmp_path / c, n=3), None, None) for c in ("l", "m", "r")]
        scene = S()
        srcs = open_rig(scene)
        (tmp_path / "r" / "f001.png").unlink()  # disappears after the listing
        with pytest.raises(FrameError, match=r"camera 'r': frame 1: .*f001.png does not exist"):
            read_rig_frame(scene, 1, sources=srcs)

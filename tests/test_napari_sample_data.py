"""Sample data: synthetic scenes rendered on demand (crowdheads_napari._sample_data)."""

import pytest

pytest.importorskip("napari")

from crowdheads_napari import _core, _sample_data  # noqa: E402

pytestmark = pytest.mark.slow


def test_render_once_then_cached(tmp_path, monkeypatch):
    calls = []
    real = _core.render_sample

    def counting(*a, **k):
        calls.append(a)
        return real(*a, **k)

    monkeypatch.setattr(_core, "render_sample", counting)
    monkeypatch.setenv("CROWDHEADS_CACHE", str(tmp_path))
    monkeypatch.setattr(_sample_data, "SAMPLE_SIZE", (160, 90))
    monkeypatch.setattr(_sample_data, "SAMPLE_FRAMES", 2)
    layers = _sample_data.sample_dense()
    assert [k["name"] for _, k, _ in layers[:3]] == ["left", "center", "right"]
    assert layers[0][0].shape == (2, 90, 160, 3)
    again = _sample_data.sample_dense()
    assert len(calls) == 1 and len(again) == len(layers)
    assert (tmp_path / "samples").is_dir()


def test_failed_render_leaves_no_cache(tmp_path, monkeypatch):
    def boom(preset, out, **k):
        (out / "partial.png").write_bytes(b"x")
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(_core, "render_sample", boom)
    with pytest.raises(RuntimeError):
        _sample_data.sample_scene("sparse", frames=1, size=(64, 36), cache=tmp_path)
    assert list(tmp_path.iterdir()) == []

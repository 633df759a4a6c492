"""Every shipped sample config is a valid scene file (frames are not shipped: not checked)."""

from pathlib import Path

import pytest

from crowdheads.config import load_scene
from crowdheads.evaluate import load_evaluation_settings

CONFIGS = sorted((Path(__file__).parents[1] / "sample_configs").glob("*.toml"))


def test_there_are_sample_configs():
    names = {p.name for p in CONFIGS}
    assert "real_rig_template.toml" in names
    assert len(CONFIGS) >= 3


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_sample_config_loads(path):
    scene = load_scene(path, check_frames=False)
    assert len(scene.cameras) >= 3
    assert scene.reference in scene.camera_ids
    for cam in scene.neighbours:
        assert cam.baseline > 0
    load_evaluation_settings(path)  # the optional [evaluation] table is valid too


def test_template_documents_every_parameter():
    """The template names each parameter with its default, so users can find them."""
    text = (Path(__file__).parents[1] / "sample_configs" / "real_rig_template.toml").read_text()
    for name in ("h_min", "h_max", "dh", "lam", "K", "K_du", "K_vu", "head_length", "bp_iterations", "ground_margin",
                 "contrast_sigma", "K_min", "theta_d", "theta_h", "theta_l", "baseline", "distortion", "intrinsics", "region",
                 "radius"):
        assert name in text, name

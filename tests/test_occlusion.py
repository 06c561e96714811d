import numpy as np
import pytest

from perception.occlusion import (
    BOTTOM,
    FULL,
    LEFT,
    N_STATES,
    NONE,
    RIGHT,
    STATE_NAMES,
    TOP,
    OcclusionConfig,
    occlude,
    occlusion_state,
)


def _grid(half=0.15, step=0.005, z=1.0):
    x, y = np.meshgrid(np.arange(-half, half + 1e-9, step), np.arange(-half, half + 1e-9, step))
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])


def test_state_names():
    assert len(STATE_NAMES) == N_STATES == 16
    assert STATE_NAMES[NONE] == "none" and STATE_NAMES[FULL] == "full"
    assert STATE_NAMES[LEFT | TOP] == "left+top"


def test_a_centred_cloud_is_not_occluded():
    assert occlusion_state(_grid()) == NONE


@pytest.mark.parametrize("psi", range(N_STATES))
def test_synthetic_crops_are_detected(psi):
    pts = _grid()
    cropped = occlude(pts, psi)
    assert occlusion_state(cropped) == psi
    if psi == FULL:
        assert len(cropped) == 0


def test_side_conventions_follow_the_optical_frame():
    pts = _grid()
    # keep only the right half (x > 0): occluded from the left
    assert occlusion_state(pts[pts[:, 0] > 0.02]) == LEFT
    # image y points down: keep the lower half → occluded from top
    assert occlusion_state(pts[pts[:, 1] > 0.02]) == TOP
    assert occlusion_state(pts[(pts[:, 1] < -0.02) & (pts[:, 0] < -0.02)]) == RIGHT | BOTTOM


def test_counts_are_density_independent():
    cfg = OcclusionConfig()
    sparse = _grid(step=0.01)
    dense = _grid(step=0.002)
    for psi in (LEFT, TOP | RIGHT):
        assert occlusion_state(occlude(sparse, psi, cfg), cfg) == occlusion_state(occlude(dense, psi, cfg), cfg) == psi
    # a few stray points beyond a line do not make that side visible
    cropped = occlude(dense, LEFT, cfg)
    stray = np.array([[-0.1, 0.0, 1.0], [-0.1, 0.001, 1.0], [-0.1, 0.002, 1.0]])
    assert occlusion_state(np.vstack([cropped, stray]), cfg) == LEFT


def test_empty_nan_and_tiny_clouds_are_fully_occluded():
    assert occlusion_state(np.zeros((0, 3))) == FULL
    assert occlusion_state(np.full((100, 3), np.nan)) == FULL
    assert occlusion_state(np.zeros((5, 3))) == FULL
    assert occlusion_state(np.zeros(7)) == FULL

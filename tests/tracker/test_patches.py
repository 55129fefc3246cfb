"""The patch kernels give OpenCV's bytes: area resize through clamped indices, and the scale batch."""

import cv2
import numpy as np
import pytest

from tracker.patches import area_kernel_applies, crop_resize_batch, extract_patch, resize_auto


def _reference_patch(image, pos_yx, size_hw, out_hw):
    """extract_patch as OpenCV does it: a border-replicated copy, then cv2.resize by the auto rule."""
    h, w = max(int(size_hw[0]), 1), max(int(size_hw[1]), 1)
    r0, c0 = int(np.floor(pos_yx[0])) - h // 2, int(np.floor(pos_yx[1])) - w // 2
    rows = np.clip(np.arange(r0, r0 + h), 0, image.shape[0] - 1)
    cols = np.clip(np.arange(c0, c0 + w), 0, image.shape[1] - 1)
    return resize_auto(np.ascontiguousarray(image[rows][:, cols]), out_hw)


@pytest.mark.parametrize("channels", [3, 1])
def test_area_kernel_equals_opencv_on_random_crops(channels):
    rng = np.random.default_rng(7)
    cv2.setNumThreads(1)
    tested = 0
    for trial in range(150):
        img_h, img_w = (int(v) for v in rng.integers(16, 300, 2))
        image = rng.integers(0, 256, (img_h, img_w, channels), dtype=np.uint8)
        if trial % 2:  # smooth content puts many sums near a rounding edge
            image = cv2.GaussianBlur(image, (7, 7), 3).reshape(img_h, img_w, channels)
        h, w = int(rng.integers(2, 2 * img_h)), int(rng.integers(2, 2 * img_w))
        out_hw = (int(rng.integers(1, h + 1)), int(rng.integers(1, w + 1)))
        pos = (float(rng.uniform(-h / 2, img_h + h / 2)), float(rng.uniform(-w / 2, img_w + w / 2)))
        got = extract_patch(image, pos, (h, w), out_hw)
        np.testing.assert_array_equal(got, _reference_patch(image, pos, (h, w), out_hw))
        tested += area_kernel_applies((h, w), out_hw)
    assert tested > 50  # most random cases take the kernel's path


def test_area_kernel_path_selection():
    assert area_kernel_applies((1048, 1048), (200, 200))  # ratio 5.24: OpenCV's general area path
    assert not area_kernel_applies((800, 400), (200, 100))  # both ratios integer: OpenCV's fast path
    assert not area_kernel_applies((100, 100), (120, 120))  # growing: linear by the auto rule
    assert not area_kernel_applies((30, 300), (10, 40))  # width above the source height: linear
    assert not area_kernel_applies((20, 10), (15, 12))  # area by the rule, but x grows


def test_scale_batch_equals_one_patch_at_a_time():
    rng = np.random.default_rng(3)
    image = cv2.GaussianBlur(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8), (5, 5), 2)
    out_hw = (16, 12)
    for pos in ((60.3, 80.9), (3.0, 158.5), (-10.0, 40.0)):
        sizes = np.array([[int(40 * 1.1**e), int(30 * 1.1**e)] for e in range(-8, 9)] + [[0, 5], [12, 16]])
        out = np.empty((len(sizes),) + out_hw + (3,), np.uint8)
        crop_resize_batch(image, pos, sizes, out)
        for s, hw in enumerate(sizes):
            np.testing.assert_array_equal(out[s], _reference_patch(image, pos, hw, out_hw))


def test_area_kernel_mask_matches_the_scalar_rule():
    from tracker.patches import _area_kernel_mask

    rng = np.random.default_rng(11)
    sizes = np.concatenate([rng.integers(1, 90, (400, 2)), [[64, 32], [32, 16], [16, 8], [33, 17]]])
    for out_hw in ((16, 8), (32, 15), (12, 21)):
        expected = [area_kernel_applies((h, w), out_hw) for h, w in sizes.tolist()]
        assert _area_kernel_mask(sizes, out_hw).tolist() == expected


@pytest.mark.parametrize("channels", [3, 1])
def test_scale_batch_kernels_equal_opencv_on_random_sizes(channels):
    """Small outputs from sources around them: linear and area paths both, near and past the borders."""
    from tracker.patches import _linear_kernel_mask

    rng = np.random.default_rng(5)
    linear = 0
    for trial in range(40):
        img_h, img_w = (int(v) for v in rng.integers(8, 90, 2))
        image = rng.integers(0, 256, (img_h, img_w, channels), dtype=np.uint8)
        out_hw = (int(rng.integers(2, 36)), int(rng.integers(2, 36)))
        sizes = rng.integers(0, 70, (12, 2))
        pos = (float(rng.uniform(-10, img_h + 10)), float(rng.uniform(-10, img_w + 10)))
        out = np.empty((len(sizes),) + out_hw + (channels,), np.uint8)
        crop_resize_batch(image, pos, sizes, out)
        for s, hw in enumerate(sizes):
            np.testing.assert_array_equal(out[s], _reference_patch(image, pos, hw, out_hw))
        linear += int(_linear_kernel_mask(np.maximum(sizes, 1), out_hw).sum())
    assert linear > 100

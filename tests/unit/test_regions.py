"""The paper's region statistic on hand-computed cases."""

import numpy as np
import pytest

from beesight.vision.config import RegionsConfig
from beesight.vision.regions import RegionSplitter, column_bounds, scale_to_universe, trimmed_mean
from beesight.vision.types import FlowField


def test_trimmed_mean_drops_k_largest_and_k_smallest():
    values = np.array([100.0, 1, 2, 3, 4, 5, 6, 7, 8, -50, 9, 1000], dtype=np.float32)
    # sorted: -50 1 2 3 4 5 6 7 8 9 100 1000 -> drop -50 1 2 and 9 100 1000
    assert trimmed_mean(values, 3) == pytest.approx((3 + 4 + 5 + 6 + 7 + 8) / 6)
    assert trimmed_mean(values, 0) == pytest.approx(values.mean())


def test_trimmed_mean_needs_more_than_2k_values():
    assert np.isnan(trimmed_mean(np.arange(6, dtype=np.float32), 3))
    assert trimmed_mean(np.arange(7, dtype=np.float32), 3) == pytest.approx(3.0)


def test_scaling_saturates_to_the_fuzzy_universe():
    assert scale_to_universe(40.0, 0.05) == pytest.approx(2.0)
    assert scale_to_universe(1e6, 0.05) == 10.0
    assert scale_to_universe(float("nan"), 0.05) == 0.0


def _field(xs, mags, valid=None, w=300, h=100):
    xs = np.asarray(xs, np.float32)
    pts = np.stack([xs, np.full_like(xs, h / 2)], axis=1)
    flow = np.stack([np.asarray(mags, np.float32), np.zeros_like(xs)], axis=1)
    v = np.ones(len(xs), bool) if valid is None else np.asarray(valid)
    return FlowField(pts, flow, v, 0.1, 1.0, (h, w))


def _textured(w=300):
    return np.full(w, 100 * 10.0, np.float32)  # mean gradient 10 grey/px over 100 rows


def test_region_statistics_hand_computed():
    cfg = RegionsConfig(trim_count=1, gain_per_px_s=0.1)
    # left: 1 2 3 4 100 -> drop 1 and 100 -> 3; middle: all 50; right: 10 20 30 -> 20
    xs = [10, 20, 30, 40, 50, 110, 120, 130, 210, 220, 230]
    mags = [1, 2, 3, 4, 100, 50, 50, 50, 10, 20, 30]
    rf = RegionSplitter(cfg)(_field(xs, mags), _textured(), derotated=False)
    assert rf.left.magnitude_px_s == pytest.approx(3.0)
    assert rf.middle.magnitude_px_s == pytest.approx(50.0)
    assert rf.right.magnitude_px_s == pytest.approx(20.0)
    assert rf.left.scaled == pytest.approx(0.3)
    assert rf.middle.scaled == pytest.approx(5.0)
    assert rf.left.n_used == 3 and rf.right.n_used == 1
    assert rf.left.flow_x_px_s == pytest.approx(np.mean([1, 2, 3, 4, 100]))
    assert rf.left.confidence == pytest.approx(1.0)


def test_invalid_samples_are_excluded_and_lower_confidence():
    cfg = RegionsConfig(trim_count=0, min_valid_fraction=0.2)
    xs = [10, 20, 30, 40, 150, 250]
    mags = [5, 5, 999, 999, 1, 1]
    valid = [True, True, False, False, True, True]
    rf = RegionSplitter(cfg)(_field(xs, mags, valid), _textured(), derotated=False)
    assert rf.left.magnitude_px_s == pytest.approx(5.0)
    assert rf.left.valid_fraction == pytest.approx(0.5)
    assert rf.left.confidence == pytest.approx(0.5)


def test_more_flow_on_the_left_gives_l_greater_than_r():
    xs = np.linspace(5, 295, 60)
    mags = np.where(xs < 100, 80.0, np.where(xs < 200, 10.0, 30.0))
    rf = RegionSplitter(RegionsConfig())(_field(xs, mags), _textured(), derotated=False)
    assert rf.left.scaled > rf.right.scaled > rf.middle.scaled


def test_no_texture_means_no_confidence_not_far_away():
    xs = np.linspace(5, 295, 60)
    rf = RegionSplitter(RegionsConfig())(
        _field(xs, np.zeros(60)), np.zeros(300, np.float32), derotated=False
    )
    assert rf.left.scaled == 0.0 and rf.left.confidence == 0.0
    assert rf.confidence == 0.0


def test_too_few_samples_gives_zero_confidence():
    rf = RegionSplitter(RegionsConfig(trim_count=3))(
        _field([10, 20, 150, 250], [5, 5, 5, 5]), _textured(), derotated=False
    )
    assert rf.left.confidence == 0.0 and rf.left.magnitude_px_s == 0.0


def test_split_fractions_move_the_boundaries():
    assert list(column_bounds(300, (0.25, 0.5, 0.25))) == [0, 75, 225, 300]
    xs = [50, 100, 200, 260]
    cfg = RegionsConfig(split_fractions=(0.25, 0.5, 0.25), trim_count=0)
    rf = RegionSplitter(cfg)(_field(xs, [1, 2, 3, 4]), _textured(), derotated=False)
    assert rf.left.magnitude_px_s == 1 and rf.middle.magnitude_px_s == 2.5
    assert rf.right.magnitude_px_s == 4


def test_row_band_excludes_samples_outside_it():
    pts = np.array([[10, 10], [20, 90], [30, 50]], np.float32)
    flow = np.array([[100, 0], [200, 0], [3, 0]], np.float32)
    field = FlowField(pts, flow, np.ones(3, bool), 0.1, 1.0, (100, 300))
    rf = RegionSplitter(RegionsConfig(rows=(0.3, 0.7), trim_count=0))(
        field, _textured(), derotated=False
    )
    assert rf.left.magnitude_px_s == pytest.approx(3.0)


def test_confidence_is_read_below_the_horizon_so_the_sky_is_not_blindness():
    """Open ground: the upper half is sky (nothing tracks), the lower half textured ground.
    Read over the whole height (as before) both sides fall below the 0.3 threshold and the
    vehicle would hold as if walls stood there; read below the horizon they are seen."""
    w, h = 300, 100
    xs, ys = np.meshgrid(np.linspace(5, 295, 30), np.linspace(5, 95, 10))
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float32)
    flow = np.tile(np.array([[10.0, 0.0]], np.float32), (len(pts), 1))
    valid = pts[:, 1] >= h / 2  # the sky tracks nothing
    field = FlowField(pts, flow, valid, 0.1, 1.0, (h, w))
    gray = np.zeros((h, w), np.uint8)
    gray[h // 2 :] = (np.indices((h - h // 2, w)).sum(axis=0) % 2 * 3).astype(np.uint8)
    from beesight.vision.preprocess import texture_profile

    below = RegionsConfig()
    rf = RegionSplitter(below)(field, texture_profile(gray, below.confidence_rows), derotated=False)
    assert min(rf.left.confidence, rf.right.confidence) > 0.9
    whole = RegionsConfig(confidence_rows=(0.0, 1.0))
    rf = RegionSplitter(whole)(field, texture_profile(gray, whole.confidence_rows), derotated=False)
    assert max(rf.left.confidence, rf.right.confidence) < 0.3
    # the flow itself is still read over the whole band (the paper's regions)
    assert rf.left.valid_fraction == pytest.approx(0.5)


def test_the_grouped_trimmed_means_are_each_groups_own_trimmed_mean():
    """The per-frame form (all regions in one sort) is the paper's statistic per region."""
    from beesight.vision.regions import trimmed_means

    rng = np.random.default_rng(3)
    values = (rng.random(400) * 40 - 5).astype(np.float32)  # negatives too
    group = rng.integers(0, 4, 400)  # 3: ignored
    got, counts = trimmed_means(values, group, 3, 3)
    for g in range(3):
        ref = np.sort(values[group == g])[3:-3].mean()
        assert got[g] == pytest.approx(float(ref), rel=1e-5)
        assert counts[g] == np.count_nonzero(group == g)
    assert np.isnan(trimmed_means(values[:5], np.zeros(5, np.intp), 1, 3)[0][0])

"""Localizers, mark drawing and segmenters on rendered scenes with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.localize import DepthLocalizer, OracleLocalizer
from pipeline.marks import draw_marks, place_labels
from pipeline.metrics import localization_score, localization_summary
from pipeline.records import Decision, Mark
from pipeline.segment import OracleSegmenter, WatershedSegmenter, watershed_regions
from pipeline.segment.watershed import WatershedConfig
from scenes.camera import Intrinsics
from scenes.errors import FreeGraspError
from scenes.generate import generate_scene
from scenes.views import Observation, default_camera, observe


@pytest.fixture(scope="module")
def views():
    return [observe(generate_scene(s, n_objects=14)) for s in (11, 12, 13)]


@pytest.mark.parametrize("labelled", [False, True])
def test_oracle_marks_sit_on_their_objects(views, labelled: bool) -> None:
    for v in views:
        loc = OracleLocalizer(min_visible=0.0, min_pixels=1, labelled=labelled)
        assert loc.name == ("oracle-labelled" if labelled else "oracle")
        marks = loc.locate(Observation.from_view(v))
        assert [m.id for m in marks] == list(range(1, len(marks) + 1))
        for m in marks:
            inst = loc.last_instances[m.id]
            assert v.instances[int(m.uv[1]), int(m.uv[0])] == inst
            # points only, like Molmo; the true class only in the labelled ablation
            assert m.label == (v.scene.spec(inst).class_name if labelled else "")
        visible = {i for i in v.object_ids.tolist() if (v.instances == i).any()}
        assert set(loc.last_instances.values()) == visible


def test_oracle_visibility_setting_drops_hidden_objects(views) -> None:
    v = views[0]
    obs = Observation.from_view(v)
    strict = OracleLocalizer(min_visible=0.6).locate(obs)
    loose = OracleLocalizer(min_visible=0.0, min_pixels=1).locate(obs)
    fractions = [v.visible_fraction(i) for i in v.object_ids.tolist()]
    assert len(strict) == sum(f >= 0.6 and (v.instances == i).sum() >= 60
                              for i, f in zip(v.object_ids.tolist(), fractions))
    assert len(strict) < len(loose)


def test_oracle_needs_truth(views) -> None:
    v = views[0]
    with pytest.raises(FreeGraspError, match="needs simulator truth"):
        OracleLocalizer().locate(Observation(v.rgb, v.depth, v.camera, None))


def test_depth_localizer_finds_most_objects_without_truth(views) -> None:
    scores = []
    for v in views:
        obs = Observation(v.rgb, v.depth, v.camera, None)  # no truth given
        marks = DepthLocalizer().locate(obs)
        targets = [i for i in v.object_ids.tolist() if (v.instances == i).sum() >= 300]
        scores.append(localization_score([m.uv for m in marks], v.instances, targets))
        assert all(m.label == "" for m in marks)
    summ = localization_summary(scores)
    assert summ["AR"] >= 0.75 and summ["AP"] >= 0.6, summ


def test_depth_localizer_on_an_empty_bin() -> None:
    from scenes.generate import Scene

    v = observe(Scene(0, (), {}))
    assert DepthLocalizer().locate(Observation.from_view(v)) == []


@pytest.mark.parametrize("size", [(640, 480), (1280, 720)])
def test_label_boxes_avoid_points_and_each_other(size: tuple[int, int]) -> None:
    W, H = size
    rng = np.random.default_rng(0)
    marks = [Mark(i + 1, (float(u), float(v))) for i, (u, v) in
             enumerate(rng.uniform([W * 0.3, H * 0.3], [W * 0.7, H * 0.7], size=(12, 2)))]
    boxes = place_labels(marks, W, H)
    overlaps = sum(1 for i, a in enumerate(boxes) for b in boxes[i + 1:]
                   if min(a.box[2], b.box[2]) > max(a.box[0], b.box[0])
                   and min(a.box[3], b.box[3]) > max(a.box[1], b.box[1]))
    assert overlaps <= 1
    for lb in boxes:  # inside the image, text height grows with resolution
        assert lb.box[0] >= 0 and lb.box[2] <= W and lb.box[1] >= 0 and lb.box[3] <= H
        assert (lb.box[3] - lb.box[1]) >= 16 * H / 480
    img = draw_marks(np.zeros((H, W, 3), np.uint8), marks, highlight=3)
    assert img.shape == (H, W, 3) and (img[..., 0] > 200).sum() > 100  # yellow digits drawn


@pytest.mark.slow
def test_segmenters_recover_true_masks(views) -> None:
    ious: list[float] = []
    region_ious: list[float] = []
    grown_true: list[tuple[int, int]] = []
    for v in views:
        obs = Observation.from_view(v)
        loc = OracleLocalizer()
        marks = loc.locate(obs)
        regions = watershed_regions(obs, marks)
        # disjoint regions
        stack = np.stack(list(regions.values()))
        assert stack.sum(axis=0).max() <= 1
        for m in marks[:6]:
            d = Decision(m.id, m.label, True, "")
            truth = v.instances == loc.last_instances[m.id]
            o = OracleSegmenter().segment(obs, d, marks)
            assert np.array_equal(o.mask, truth)
            region = regions[m.id]
            assert np.array_equal(WatershedSegmenter().segment(obs, d, marks).mask, region)
            w = WatershedSegmenter(WatershedConfig(grow_px=20)).segment(obs, d, marks)
            assert not (region & ~w.mask).any()  # the region, grown over its surface ...
            others = stack.any(axis=0) & ~region
            assert not (w.mask & others).any()  # ... onto no other mark's region
            added = w.mask & ~region
            grown_true.append((int((added & truth).sum()), int(added.sum())))
            ious.append((w.mask & truth).sum() / (w.mask | truth).sum())
            region_ious.append((region & truth).sum() / (region | truth).sum())
    assert np.median(ious) >= 0.7 and np.mean(np.array(ious) >= 0.5) >= 0.7
    assert np.mean(ious) > np.mean(region_ious)
    on_object, added = np.sum(grown_true, axis=0)
    assert added > 0 and on_object / added >= 0.9  # what the growth adds is the object's


def test_segmenter_unknown_mark(views) -> None:
    obs = Observation.from_view(views[0])
    with pytest.raises(FreeGraspError, match="not among the marks"):
        OracleSegmenter().segment(obs, Decision(99, "x", True, ""), [Mark(1, (10.0, 10.0))])


@pytest.mark.slow
def test_marks_legible_at_d415_resolution() -> None:
    scene = generate_scene(11, n_objects=6)
    v = observe(scene, default_camera(intrinsics=Intrinsics.realsense_d415_1280x720()))
    marks = OracleLocalizer().locate(Observation.from_view(v))
    assert len(marks) >= 4
    boxes = place_labels(marks, 1280, 720)
    assert min(b.box[3] - b.box[1] for b in boxes) >= 24


def test_depth_marks_name_parts_with_the_pipeline_s_recognizer() -> None:
    """One learned recognizer per pipeline: the depth localizer joins parts with the
    pipeline's (one weights load), and loads its own only when the pipeline has none."""
    from pipeline.backends import BackendChoice

    p = BackendChoice(localizer="depth").build()
    assert p.recognizer is not None and p.localizer.recognizer is p.recognizer
    alone = BackendChoice(localizer="depth", recognizer="none").build()
    assert alone.recognizer is None and alone.localizer.recognizer is None


@pytest.mark.slow
def test_depth_marks_regions_grow_from_their_segments(views) -> None:
    """The depth localizer hands each mark its segment; the pipeline's regions are the
    watershed seeded by those segments: disjoint, each holding its mark and its segment,
    and closer to the true masks than the watershed seeded by a disc at each mark (the
    disc loses an object's low-lying pixels to the floor)."""
    from pipeline.backends import BackendChoice

    pipe = BackendChoice(localizer="depth", reasoner="oracle").build()
    seeded_iou, disc_iou = [], []
    for v in views:
        obs = Observation(v.rgb, v.depth, v.camera, None)
        marks, segs = pipe.localizer.locate_regions(obs)
        assert [m.id for m in marks] == sorted(segs)
        seen = pipe.perceive(obs)
        assert [m.uv for m in seen.marks] == [m.uv for m in marks]
        stack = np.stack(list(seen.regions.values()))
        assert stack.sum(axis=0).max() <= 1
        discs = watershed_regions(obs, marks)
        for m in marks:
            u, v_ = round(m.uv[0]), round(m.uv[1])
            assert seen.regions[m.id][v_, u] and segs[m.id][v_, u]
            assert not (segs[m.id] & ~seen.regions[m.id]).any()
            inst = int(v.instances[v_, u])
            if inst == 0:
                continue
            truth = v.instances == inst
            for got, out in ((seen.regions[m.id], seeded_iou), (discs[m.id], disc_iou)):
                out.append((got & truth).sum() / (got | truth).sum())
    # measured: mean IoU 0.85 against 0.81, median 0.92 against 0.89
    assert np.mean(seeded_iou) > np.mean(disc_iou) + 0.025, (np.mean(seeded_iou), np.mean(disc_iou))


@pytest.mark.slow
def test_points_grow_their_regions_from_the_depth_segment_they_are_alone_in(views) -> None:
    """Oracle points (as Molmo's) carry no segment: each is seeded with the depth segment
    under it when no other point shares it. A second point on the same segment leaves
    both unseeded; the seeded regions are closer to the true masks than disc-grown ones."""
    from pipeline.backends import BackendChoice
    from pipeline.segment.watershed import point_seeds

    pipe = BackendChoice(localizer="oracle", reasoner="oracle").build()
    seeded_iou, disc_iou = [], []
    for v in views:
        obs = Observation.from_view(v)
        seen = pipe.perceive(obs)
        blind = obs.without_truth()
        seeds = point_seeds(blind, seen.marks)
        assert seeds and set(seeds) <= {m.id for m in seen.marks}
        for m in seen.marks:
            u, v_ = round(m.uv[0]), round(m.uv[1])
            if m.id in seeds:
                assert seeds[m.id][v_, u] and not (seeds[m.id] & ~seen.regions[m.id]).any()
        # a second point on a seeded segment: neither is seeded any more
        first = next(m for m in seen.marks if m.id in seeds)
        ys, xs = np.nonzero(seeds[first.id])
        twin = Mark(999, (float(xs[len(xs) // 2]), float(ys[len(ys) // 2])), "")
        again = point_seeds(blind, [*seen.marks, twin])
        assert first.id not in again and twin.id not in again
        assert set(again) == set(seeds) - {first.id}
        discs = watershed_regions(blind, seen.marks)
        for m in seen.marks:
            truth = v.instances == pipe.localizer.last_instances[m.id]
            for got, out in ((seen.regions[m.id], seeded_iou), (discs[m.id], disc_iou)):
                out.append((got & truth).sum() / (got | truth).sum())
    # measured: mean IoU 0.85 against 0.82
    assert np.mean(seeded_iou) > np.mean(disc_iou) + 0.02, (np.mean(seeded_iou), np.mean(disc_iou))


def test_the_grasp_mask_is_the_region_the_reasoner_saw(views) -> None:
    """With the default ``watershed`` segmenter the proposal's mask is the perception's
    region of the chosen mark (seeded by its depth segment), not a second watershed from
    discs; a segmenter without regions (``oracle``) gives its own mask; a mark perception
    has no region for falls back to the disc-seeded watershed."""
    from dataclasses import replace

    from pipeline.backends import BackendChoice

    pipe = BackendChoice(localizer="oracle", reasoner="oracle").build()
    v = views[0]
    obs = Observation.from_view(v)
    seen = pipe.perceive(obs)
    blind = obs.without_truth()
    discs = watershed_regions(blind, seen.marks)
    differs = 0
    for m in seen.marks:
        d = Decision(m.id, "", True, "test")
        mask = pipe.segment(obs, d, seen.marks, seen.regions)
        assert mask.mark_id == m.id and np.array_equal(mask.mask, seen.regions[m.id])
        differs += not np.array_equal(mask.mask, discs[m.id])
        inst = pipe.localizer.last_instances[m.id]
        oracle = replace(pipe, segmenter=OracleSegmenter()).segment(obs, d, seen.marks, seen.regions)
        assert np.array_equal(oracle.mask, v.instances == inst)
    assert differs >= len(seen.marks) // 3  # the seeded regions are not the disc-grown ones
    m = seen.marks[0]
    fallback = pipe.segment(obs, Decision(m.id, "", True, "test"), seen.marks, {})
    assert np.array_equal(fallback.mask, discs[m.id])


def test_perception_grows_its_regions_with_the_watershed_segmenter_s_settings(views) -> None:
    """The grasp mask is the perceived region, so a segmenter configured otherwise (here a
    flood on lightness only, which draws other borders) changes the regions perception
    grows: they are the ones ``watershed_regions`` gives with that configuration."""
    from dataclasses import replace

    from pipeline.backends import BackendChoice
    from pipeline.segment.watershed import WatershedConfig, point_seeds

    pipe = BackendChoice(localizer="oracle", reasoner="oracle").build()
    cfg = WatershedConfig(seed_radius=6, colour_weight=1.0)
    tuned = replace(pipe, segmenter=WatershedSegmenter(cfg))
    obs = Observation.from_view(views[1])
    default, seen = pipe.perceive(obs), tuned.perceive(obs)
    blind = obs.without_truth()
    expected = watershed_regions(blind, seen.marks, cfg, point_seeds(blind, seen.marks))
    assert seen.regions.keys() == expected.keys()
    assert all(np.array_equal(seen.regions[k], expected[k]) for k in expected)
    assert any(not np.array_equal(seen.regions[k], default.regions[k]) for k in expected)
    d = Decision(seen.marks[0].id, "", True, "test")
    assert np.array_equal(tuned.segment(obs, d, seen.marks, seen.regions).mask,
                          expected[seen.marks[0].id])

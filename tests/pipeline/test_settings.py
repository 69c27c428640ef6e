"""Backend settings from a config file (``pipeline.settings``): nested TOML tables set
single thresholds of the embedded backends' dataclasses, the rest keep their defaults,
and a wrong key or value is refused with the valid ones named; ``bench localize`` hands
the judged localizer its settings and its oracle peer none."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import pytest

from pipeline.backend_config import load_backend_config
from pipeline.backend_errors import BackendError
from pipeline.backends import BackendChoice, make
from pipeline.evaluation.localization import localization_reports
from pipeline.localize.depth import DepthLocalizerConfig, segments
from pipeline.localize.merge_parts import MergeConfig
from pipeline.reasoning.geometric import GeometricConfig
from pipeline.reasoning.grounding import GroundingConfig
from pipeline.segment.watershed import WatershedConfig
from scenes.generate import generate_scene
from scenes.views import Observation, observe

TOML = """
[backends]
localizer = "depth"

[localizer]
join_parts = true

[localizer.merge]
absorb_prior = 0.02
size_slack = 2          # an integer where a float is meant is a float
width_slack = 1e9      # no limit in practice (inf and nan are refused)

[localizer.config]
depth_jump = 0.005

[reasoner.grounding]
recognized_full = 0.2

[reasoner.occlusion]

[segmenter.config]
grow_px = 20
"""


def _changed(default: object, given: object) -> dict[str, tuple[object, object]]:
    a, b = asdict(default), asdict(given)  # type: ignore[call-overload]
    return {k: (a[k], b[k]) for k in a if a[k] != b[k]}


def test_a_config_file_sets_single_thresholds_and_keeps_the_rest(tmp_path: Path) -> None:
    f = tmp_path / "freegrasp.toml"
    f.write_text(TOML)
    choice = load_backend_config(f)
    loc, reasoner = choice.make("localizer"), choice.make("reasoner")
    assert _changed(MergeConfig(), loc.merge) == {
        "absorb_prior": (0.05, 0.02), "size_slack": (1.15, 2.0),
        "width_slack": (1.15, 1e9)}
    assert isinstance(loc.merge.size_slack, float)
    assert _changed(DepthLocalizerConfig(), loc.config) == {"depth_jump": (0.004, 0.005)}
    assert loc.join_parts and loc.name == "depth"
    assert _changed(GeometricConfig(), reasoner.config) == {
        "grounding": (asdict(GroundingConfig()), asdict(GroundingConfig(recognized_full=0.2)))}
    assert make("reasoner", "geometric").config == GeometricConfig()  # no options: defaults
    assert _changed(WatershedConfig(), choice.make("segmenter").config) == {"grow_px": (0, 20)}


@pytest.mark.parametrize(("options", "says"), [
    ({"merge": {"absorb": 0.1}}, "[localizer.merge] of the depth localizer: unknown option "
                                 "'absorb'; valid: absorb_below, absorb_prior, bridge_cover"),
    ({"merge": 0.1}, "merge must be a table of settings ([localizer.merge]), not 0.1"),
    ({"join_parts": 1}, "join_parts must be true or false, not 1"),
    ({"merge": {"touch_px": 2.5}}, "touch_px must be a whole number, not 2.5"),
    ({"merge": {"touch_px": True}}, "touch_px must be a whole number, not True"),
    ({"merge": {"size_slack": "big"}}, "size_slack must be a number, not 'big'"),
    ({"recognizer": "mine"}, "unknown option 'recognizer'; valid: config, join_parts, merge"),
    ({"name": "renamed"}, "unknown option 'name'"),  # records report the backend by it
])
def test_a_wrong_setting_is_refused_with_what_is_valid(options: dict, says: str) -> None:
    with pytest.raises(BackendError) as err:
        BackendChoice(localizer="depth", options={"localizer": options}).make("localizer")
    assert says in str(err.value)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "+nan"])
def test_a_config_refuses_non_finite_numbers_in_every_table(tmp_path: Path, value: str) -> None:
    """TOML reads ``nan`` and ``inf`` as floats; no threshold, weight or temperature means
    anything there, whichever backend's table holds it, nested or in a list."""
    tables = {"[localizer.merge]\nabsorb_prior": "[localizer.merge] absorb_prior",
              "[reasoner]\ntemperature": "[reasoner] temperature",
              "[grasper]\nwidths": "[grasper.widths] 1"}
    for head, says in tables.items():
        f = tmp_path / "freegrasp.toml"
        f.write_text(f"{head} = {'[0.1, ' + value + ']' if 'widths' in head else value}\n")
        with pytest.raises(BackendError, match="give a finite number") as err:
            load_backend_config(f)
        assert str(err.value).startswith(f"{f}: {says} = ")
    with pytest.raises(BackendError, match=r"absorb_prior = (nan|inf|-inf): give a finite"):
        make("localizer", "depth", merge={"absorb_prior": float(value)})  # not from a file too


def test_options_for_another_backend_are_refused_before_anything_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """[localizer.merge] is the depth localizer's; with the oracle localizer chosen (the
    default) the same check refuses it in doctor and every command, with one line and exit
    2, where ``run`` died of a TypeError and ``doctor`` said all was well."""
    from console.cli import main
    from pipeline.backend_config import check_choice

    f = tmp_path / "freegrasp.toml"
    f.write_text("[localizer.merge]\nabsorb_prior = 0.02\n")
    with pytest.raises(BackendError, match=r"\[localizer\] of the oracle localizer: unknown "
                                           r"option 'merge'; valid: labelled, min_pixels"):
        check_choice(load_backend_config(f))
    f2 = tmp_path / "baseline.toml"
    f2.write_text('[backends]\nreasoner = "random-free"\n[reasoner]\ncolour = 1\n')
    with pytest.raises(BackendError, match=r"\[reasoner\] of the random-free reasoner: .*"
                                           r"unexpected keyword argument 'colour'"):
        check_choice(load_backend_config(f2))
    assert check_choice(load_backend_config(f).__class__()) is not None  # no options: fine
    for argv in (["doctor"], ["run", "--scene", str(tmp_path / "none")],
                 ["eval", "static", "--dataset", str(tmp_path), "--out", str(tmp_path / "o")]):
        assert main([*argv, "--config", str(f)]) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "unknown option 'merge'" in err, (argv, err)


def test_the_reasoner_refuses_an_unknown_grounding_threshold() -> None:
    with pytest.raises(BackendError, match=r"\[reasoner.grounding\] of the geometric reasoner: "
                                           r"unknown option 'recognised_full'.*recognized_full"):
        make("reasoner", "geometric", grounding={"recognised_full": 0.2})


@pytest.mark.slow
def test_bench_localize_gives_the_judged_localizer_its_settings() -> None:
    """Without joining, the depth localizer marks each depth segment once: as many marks
    as the segmentation alone finds. The oracle peer gets no localizer settings (it has
    no ``join_parts`` and would refuse it)."""
    base = BackendChoice(localizer="depth", options={"localizer": {"join_parts": False}})
    reports = localization_reports(("depth", "oracle"), n_scenes=1, seed=9000, n_objects=10,
                                   base=base)
    obs = Observation.from_view(observe(generate_scene(9000, n_objects=10)))
    assert reports["depth"].views[0].marks == len(segments(obs, DepthLocalizerConfig()))
    assert reports["oracle"].views[0].marks > 0
    joined = localization_reports(("depth",), n_scenes=1, seed=9000, n_objects=10)
    assert joined["depth"].views[0].marks < reports["depth"].views[0].marks  # it joins here


def test_a_variant_keeps_the_settings_of_the_backend_it_names() -> None:
    from pipeline.evaluation.suite import variant_choice

    merge = {"merge": {"absorb_prior": 0.02}}
    on_depth = BackendChoice(localizer="depth", options={"localizer": merge})
    assert variant_choice(on_depth, "depth-marks").options == {"localizer": merge}
    assert variant_choice(on_depth, "depth-marks").make("localizer").merge.absorb_prior == 0.02
    on_oracle = BackendChoice(options={"localizer": {"min_visible": 0.1}})
    assert variant_choice(on_oracle, "depth-marks").options == {}  # meant for the oracle
    assert variant_choice(on_oracle, "ours").options == {"localizer": {"min_visible": 0.1}}

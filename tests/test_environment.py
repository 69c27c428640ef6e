"""Reproducibility: constraints.txt pins every dependency at a version pyproject admits, and
builds and evaluations record the versions they ran with."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy
import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from scenes.environment import PHYSICS, package_versions, physics_differences
from scenes.errors import DatasetError

ROOT = Path(__file__).resolve().parents[1]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not an exact pin"
            pins[canonicalize_name(name)] = version
    return pins


def test_every_dependency_is_pinned_within_its_range() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [*project["dependencies"], *(r for extra in project["optional-dependencies"].values()
                                        for r in extra)]
    pins = _pins()
    for text in reqs:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is not pinned in constraints.txt"
        assert req.specifier.contains(pins[name], prereleases=True), \
            f"constraints.txt pins {req.name}=={pins[name]}, outside pyproject's {req.specifier}"


def test_the_installed_packages_are_the_pinned_ones() -> None:
    pins = _pins()
    for name, version in package_versions(PHYSICS).items():
        if name != "python":
            assert pins[canonicalize_name(name)] == version, name


def test_versions_are_recorded_and_compared() -> None:
    v = package_versions()
    assert v["numpy"] == numpy.__version__ and v["python"].count(".") == 2
    assert package_versions(("no-such-package-xyz",))["no-such-package-xyz"] == "not installed"
    assert physics_differences(None) == []
    assert physics_differences(dict(v)) == []
    old = {**v, "pybullet": "3.2.5"}
    assert physics_differences(old) == [f"pybullet 3.2.5 then, {v['pybullet']} now"]


def test_a_build_made_with_other_physics_is_not_resumed(tmp_path: Path) -> None:
    from scenes.class_ids import CLASS_IDS
    from scenes.dataset_build import build_dataset
    from scenes.generate import GenerationConfig

    meta = {"seed": 3, "scenarios": 6, "config": GenerationConfig().__dict__,
            "class_ids": CLASS_IDS, "packages": {**package_versions(), "numpy": "1.0.0"}}
    (tmp_path / "dataset.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match=r"other physics packages \(numpy 1\.0\.0 then"):
        build_dataset(tmp_path, 6, seed=3, workers=1)


def test_the_cpu_is_named_from_cpuinfo(tmp_path: Path) -> None:
    from scenes.environment import cpu_model, machine_description

    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B13\n"
                    "processor\t: 1\nmodel name\t: AMD EPYC 7B13\n")
    assert cpu_model(info) == "AMD EPYC 7B13"
    info.write_text("processor\t: 0\nmodel name\t:   \n")  # named nothing: fall back
    assert cpu_model(info) == cpu_model(tmp_path / "absent") != ""
    assert machine_description().startswith(cpu_model())


@pytest.mark.slow
def test_a_build_records_the_machine_it_ran_on(tmp_path: Path) -> None:
    from scenes.dataset_build import build_dataset
    from scenes.environment import machine_description

    build_dataset(tmp_path, 6, seed=3, workers=1)
    meta = json.loads((tmp_path / "dataset.json").read_text())
    assert meta["machine"] == machine_description() and meta["packages"] == package_versions()

"""Ready to publish: licence, citation, changelog and version agree with each other."""

from pathlib import Path

import gymnasium as gym
import pytest

import ilc_gym

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_license_file_is_the_mit_licence_pyproject_declares():
    assert PYPROJECT["license"] == "MIT" and PYPROJECT["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


def test_version_is_one_number_in_pyproject_package_and_citation():
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert PYPROJECT["version"] == ilc_gym.__version__ == str(cff["version"])
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "MIT"
    (paper,) = cff["references"]
    assert paper["title"].startswith("Simulation-based design of monotonically convergent")


def test_changelog_records_the_version_and_every_registered_env_id():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [{ilc_gym.__version__}]" in text and "## [0.1.0]" in text
    ids = [k for k, s in gym.registry.items() if str(s.entry_point).startswith("ilc_gym")]
    for env_id in ids:
        assert f"`{env_id}`" in text, env_id


def test_the_paper_is_cited_not_pointed_to_by_a_path_outside_the_repository():
    for path in ("README.md", "ilc_gym/reproduce/paper_reproduction.md.in",
                 "experiments/results/paper_reproduction.md"):  # fmt: skip
        text = (ROOT / path).read_text()
        assert "shared/paper" not in text, path
        assert "Archives of Control Sciences" in text and "Delchev" in text, path


def test_the_archive_is_package_data_and_the_wheel_smoke_ranks_an_outside_tuner_with_it():
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]
    assert "study/data/archive.json.gz" in tool["setuptools"]["package-data"]["agents"]
    assert (ROOT / "agents" / "study" / "data" / "archive.json.gz").stat().st_size < 3_000_000
    smoke = (ROOT / ".ci" / "smoke_wheel.py").read_text()
    for piece in ("ilc_gym_random_tuner", "--like-archive", "cmaes-switch", "archive version"):
        assert piece in smoke, piece
    assert "smoke_wheel.py" in (ROOT / ".ci" / "run").read_text()

"""Skill files: exact round trip without pickle, version and shape checks, atomic writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from learning.skill import SkillConfig, fit_skill
from learning.skill_file import SKILL_FORMAT_VERSION, load_skill, save_skill
from tests.learning.helpers import object_pose, synthetic_demos


@pytest.fixture(scope="module")
def skill_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    skill = fit_skill(synthetic_demos(3, 120), SkillConfig(n_components=5, n_samples=80, n_database=40))
    return save_skill(tmp_path_factory.mktemp("skill") / "pick.npz", skill)


def rewrite(src: Path, dst: Path, **changes: np.ndarray) -> Path:
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    np.savez(dst, **arrays)  # type: ignore[arg-type]
    return dst


def test_round_trip_is_exact(skill_path: Path) -> None:
    skill = load_skill(skill_path)
    again = load_skill(save_skill(skill_path.with_name("copy.npz"), skill))
    for name in ("q_ref", "gmm_weights", "gmm_means", "gmm_covariances"):
        np.testing.assert_array_equal(getattr(again, name), getattr(skill, name))
    np.testing.assert_array_equal(again.database.cov, skill.database.cov)
    assert (again.frame, again.duration, again.length_scale) == (skill.frame, skill.duration, skill.length_scale)
    T = object_pose(1)
    np.testing.assert_array_equal(again.plan(T, n=20).positions, skill.plan(T, n=20).positions)
    # plain arrays: numpy alone reads the file with pickle disabled
    with np.load(skill_path, allow_pickle=False) as z:
        assert str(z["format"]) == "tidybot-skill" and int(z["format_version"]) == SKILL_FORMAT_VERSION
        assert z["database_mean"].shape == (40, 6)


def test_refuses_to_overwrite(skill_path: Path) -> None:
    before = skill_path.read_bytes()
    with pytest.raises(FileExistsError, match="pick.npz already exists"):
        save_skill(skill_path, load_skill(skill_path))
    assert skill_path.read_bytes() == before
    assert not list(skill_path.parent.glob(".tmp-*"))


def test_rejects_other_versions_shapes_and_pickles(skill_path: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="format version 2, this toolkit reads version 1"):
        load_skill(rewrite(skill_path, tmp_path / "v2.npz", format_version=np.array(2)))
    with pytest.raises(ValueError, match=r"database_mean must have shape \(40, 6\).*\(40, 5\)"):
        load_skill(rewrite(skill_path, tmp_path / "m.npz", database_mean=np.zeros((40, 5))))
    with pytest.raises(ValueError, match="q_ref: not unit length"):
        load_skill(rewrite(skill_path, tmp_path / "q.npz", q_ref=np.array([2.0, 0, 0, 0])))
    with pytest.raises(ValueError, match="database_cov contains NaN"):
        load_skill(rewrite(skill_path, tmp_path / "n.npz", database_cov=np.full((40, 6, 6), np.nan)))
    with pytest.raises(ValueError, match="not a skill file"):
        load_skill(rewrite(skill_path, tmp_path / "f.npz", format=np.array("something-else")))
    obj = np.empty(1, dtype=object)
    obj[0] = {"evil": 1}
    with pytest.raises(ValueError, match="contains pickled objects"):
        load_skill(rewrite(skill_path, tmp_path / "p.npz", frame=obj))
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="not an .npz skill file .not a zip archive"):
        load_skill(tmp_path / "junk.npz")
    with pytest.raises(ValueError, match="no such skill file"):
        load_skill(tmp_path / "missing.npz")

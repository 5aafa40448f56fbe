"""Skills learned elsewhere replace the taught ones, and must be in the planner's frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.errors import InputError
from demo import teacher
from demo.skills import FRAMES, Skills, load_skills, teach, with_skill_files
from learning.skill import SkillConfig, fit_skill
from learning.skill_file import save_skill


@pytest.fixture(scope="module")
def taught(tmp_path_factory: pytest.TempPathFactory) -> tuple[Skills, Path]:
    out = tmp_path_factory.mktemp("skills")
    return teach(out, teacher.TeacherConfig(n_demos=3, seed=1)), out


def test_a_skill_file_replaces_only_the_named_skill(taught: tuple[Skills, Path], tmp_path: Path) -> None:
    skills, out = taught
    assert {s.frame for s in skills.as_dict().values()} == set(FRAMES.values())
    other = fit_skill(teacher.pick_demonstrations(teacher.TeacherConfig(n_demos=3, seed=7)), SkillConfig("approach"))
    save_skill(tmp_path / "pick.npz", other)
    mixed = with_skill_files(skills, {"pick": tmp_path / "pick.npz"})
    np.testing.assert_array_equal(mixed.pick.database.mean, other.database.mean)
    assert not np.array_equal(mixed.pick.database.mean, skills.pick.database.mean)
    assert mixed.place is skills.place and mixed.place_bin is skills.place_bin
    assert with_skill_files(skills, {}) == skills
    assert load_skills(out).pick.frame == "approach"


def test_a_skill_in_another_frame_or_of_no_known_name_is_refused(taught: tuple[Skills, Path]) -> None:
    skills, out = taught
    with pytest.raises(
        InputError, match=r"--skill pick=.*place_bin.npz: the skill is in frame 'bin', .* needs 'approach'"
    ):
        with_skill_files(skills, {"pick": out / "place_bin.npz"})
    with pytest.raises(InputError, match="--skill grasp=...: expected one of pick, place, place_bin"):
        with_skill_files(skills, {"grasp": out / "pick.npz"})

"""Teach the pick and place skills: simulated demonstrations in, learned skill files out."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

from common.errors import InputError
from demo.motion import IK
from demo.teacher import TeacherConfig, pick_demonstrations, place_demonstrations
from learning.demonstrations import write_demonstrations
from learning.skill import Skill, SkillConfig, fit_skill
from learning.skill_file import load_skill, save_skill
from sim import robot


@dataclass(frozen=True)
class Skills:
    """The learned skills of the workstation task."""

    pick: Skill  # in the frame "approach": approach a clamp and reach its grasp
    place: Skill  # in the frame "carry": carry a lifted clamp to the drop pose (the default planner)
    place_bin: Skill  # in the frame "bin", as in the thesis: the same demonstrations (planner "vanilla")

    def as_dict(self) -> dict[str, Skill]:
        """The skills by name, as demo.planning reads them."""
        return {"pick": self.pick, "place": self.place, "place_bin": self.place_bin}


FRAMES = {"pick": "approach", "place": "carry", "place_bin": "bin"}
"""The skill frame each of the task's skills is learned in (see :class:`Skills`)."""


LENGTH_SCALE = 0.25
"""KMP length scale (phase units) of the pick skill: long enough that the start via point (wherever the
hand is) blends smoothly into the learned motion, as the thesis found necessary (section 3.2.3)."""
PLACE_LENGTH_SCALE = 0.5
"""KMP length scale (phase units) of the place skill.  Its demonstrations start anywhere on the table
while the skill frame is the bin's, so the start via point must carry further into the motion: at 0.25 a
path from a clamp near the robot's base cut low past the base, out of the Panda's reach (54 of 72
clamp/bin pairs reachable, against 69 of 72 at 0.5; the other three are out of reach at any scale)."""


def teach(out: Path, teacher: TeacherConfig | None = None, ik: IK | None = None) -> Skills:
    """Record demonstrations into ``out/demos/{pick,place}``, learn the skills, save them as skill files.

    ``ik`` checks that the Panda can follow every demonstration (default: a Panda of its own).
    """
    teacher = teacher or TeacherConfig()
    ik = ik or robot.ik_solver()
    pick_demos = pick_demonstrations(teacher, ik)
    place_demos = place_demonstrations(teacher, ik)
    for name, demos in (("pick", pick_demos), ("place", place_demos)):
        (out / "demos" / name).mkdir(parents=True, exist_ok=True)
        write_demonstrations(out / "demos" / name, demos, overwrite=True)
    skills = Skills(
        fit_skill(pick_demos, SkillConfig(frame="approach", length_scale=LENGTH_SCALE)),
        fit_skill(place_demos, SkillConfig(frame="carry", length_scale=PLACE_LENGTH_SCALE)),
        fit_skill(place_demos, SkillConfig(frame="bin", length_scale=PLACE_LENGTH_SCALE)),
    )
    for name, skill in skills.as_dict().items():
        save_skill(out / f"{name}.npz", skill, overwrite=True)
    return skills


def load_skills(out: Path) -> Skills:
    """The skills saved by :func:`teach`."""
    return Skills(*(load_skill(out / f"{name}.npz") for name in ("pick", "place", "place_bin")))


def with_skill_files(skills: Skills, files: Mapping[str, str | Path]) -> Skills:
    """``skills`` with those named in ``files`` (``pick``, ``place``, ``place_bin``) read from skill files.

    A skill learned elsewhere (recorded with ``python -m recorder``, fitted with ``python -m
    learning fit``) replaces the taught one; it must be in the frame the planner uses for it
    (:data:`FRAMES`).  InputError names a wrong name or frame; LearningError an unreadable file.
    """
    loaded = {}
    for name, path in files.items():
        if name not in FRAMES:
            raise InputError(f"--skill {name}=...: expected one of {', '.join(FRAMES)}")
        skill = load_skill(path)
        if skill.frame != FRAMES[name]:
            raise InputError(
                f"--skill {name}={path}: the skill is in frame {skill.frame!r}, the planner needs {FRAMES[name]!r}"
                f" (fit it with python -m learning fit --frame {FRAMES[name]})"
            )
        loaded[name] = skill
    return replace(skills, **loaded)

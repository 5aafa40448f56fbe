"""Recorded demonstrations into the demo's skill files: ``pick.npz``, ``place.npz``, ``place_bin.npz``.

The same fits as :func:`demo.skills.teach` (its frames and KMP length scales), from folders the
recorder wrote, so that :func:`demo.skills.load_skills` reads the result.
"""

from __future__ import annotations

from pathlib import Path

from common.errors import InputError
from common.files import check_writable
from learning.demonstrations import read_demonstrations

SKILL_FRAMES = {"pick": ("pick", "approach"), "place": ("place", "carry"), "place_bin": ("place", "bin")}
"""Skill file -> (demonstrations it is fitted to, skill frame), as :func:`demo.skills.teach` fits them."""


def fit_recorded_skills(pick: Path, place: Path, out: Path, overwrite: bool = False) -> list[Path]:
    """Fit and save the three skills from the recorded ``pick`` and ``place`` folders into ``out``."""
    from demo.skills import LENGTH_SCALE, PLACE_LENGTH_SCALE
    from learning.skill import SkillConfig, fit_skill
    from learning.skill_file import save_skill

    targets = [check_writable(out / f"{name}.npz", overwrite, "skill file") for name in SKILL_FRAMES]
    demos = {"pick": read_demonstrations(pick)[0], "place": read_demonstrations(place)[0]}
    for kind, frame in SKILL_FRAMES.values():
        missing = [d.name for d in demos[kind] if frame not in d.frames]
        if missing:
            raise InputError(
                f"{kind} demonstrations {', '.join(missing)} carry no {frame!r} frame (recorded without it)"
            )
    scale = {"pick": LENGTH_SCALE, "place": PLACE_LENGTH_SCALE, "place_bin": PLACE_LENGTH_SCALE}
    for path, (name, (kind, frame)) in zip(targets, SKILL_FRAMES.items()):
        skill = fit_skill(demos[kind], SkillConfig(frame=frame, length_scale=scale[name]))
        save_skill(path, skill, overwrite=overwrite)
    return targets

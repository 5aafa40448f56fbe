"""The project builds into one wheel: every package, the shipped weights, the pinned dependencies, nothing else."""

from __future__ import annotations

import email
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.conftest import REPO

PACKAGES = (
    "common", "geometry", "sim", "dataset", "datagen", "detector", "calibration", "pose", "learning", "demo", "recorder"
)  # fmt: skip
SHIPPED = ("best.pt", "best.onnx", "args.json", "metrics.csv", "curves.png")
"""Files of detector/weights/, the package data."""
NOT_SHIPPED = ("tests", "bench", "scripts", "data", "runs", "assets")
SKIP_TOP = {".venv", ".git", "data", "runs", "build", "dist", "assets"}


def requirements(path: Path) -> list[str]:
    """Requirement lines of a requirements file, comments dropped (pip: ``#`` starting a line or after a blank)."""
    lines = (line.split(" #")[0].strip() for line in path.read_text().splitlines())
    return [line for line in lines if line and not line.startswith("#")]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The wheel ``pip wheel --no-deps --no-build-isolation .`` builds from a copy of the working tree, and the copy.

    A copy, because setuptools writes build/ and *.egg-info/ into the folder it builds (two test runs at once
    would share them, and a stale build/lib leaks into the next wheel).  data/ and runs/ are replaced by
    folders that look like packages, which must stay out all the same.
    """
    tmp = tmp_path_factory.mktemp("packaging")
    src = tmp / "src"

    def ignore(folder: str, names: list[str]) -> set[str]:
        top = Path(folder) == REPO
        return {
            n for n in names if n == "__pycache__" or n.endswith((".egg-info", "_cache")) or (top and n in SKIP_TOP)
        }

    shutil.copytree(REPO, src, ignore=ignore)
    for name in ("data", "runs"):
        (src / name / "probe").mkdir(parents=True)
        (src / name / "__init__.py").write_text("")
        (src / name / "probe" / "__init__.py").write_text("")
    out = tmp / "wheels"
    cmd = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index"]
    done = subprocess.run(
        [*cmd, "--disable-pip-version-check", "-w", str(out), "."], cwd=src, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-3000:]
    (wheel,) = out.glob("*.whl")
    return wheel, src


def test_the_wheel_holds_every_package_and_the_shipped_weights_only(built: tuple[Path, Path]) -> None:
    wheel, src = built
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        for name in ("best.pt", "best.onnx"):
            assert z.read(f"detector/weights/{name}") == (REPO / "detector" / "weights" / name).read_bytes(), name
        shipped = sum(z.getinfo(f"detector/weights/{name}").file_size for name in SHIPPED)
    assert shipped < 10_000_000, f"shipped weights take {shipped} bytes (the limit is 10 MB)"
    for package in PACKAGES:
        assert f"{package}/__init__.py" in names, package
    for name in SHIPPED:
        assert f"detector/weights/{name}" in names, name
    for name in ("recorder/static/index.html", "recorder/scripts/pick.json", "recorder/scripts/place.json"):
        assert name in names, name
    tops = {n.split("/")[0] for n in names}
    assert tops - set(PACKAGES) == {"tidybot_toolkit-0.1.0.dist-info"}
    assert not [n for n in names if n.split("/")[0] in NOT_SHIPPED]
    # every module of the copied tree is in the wheel (a subpackage missing from the list would not be)
    for package in PACKAGES:
        for path in (src / package).rglob("*.py"):
            assert path.relative_to(src).as_posix() in names, path


def test_the_dependencies_are_the_pins_of_the_requirements_files(built: tuple[Path, Path]) -> None:
    with zipfile.ZipFile(built[0]) as z:
        meta = email.message_from_bytes(z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))))
    deps = meta.get_all("Requires-Dist") or []
    assert [d for d in deps if "extra ==" not in d] == requirements(REPO / "requirements.txt")
    assert [d.split(";")[0].strip() for d in deps if 'extra == "dev"' in d] == requirements(
        REPO / "requirements-dev.txt"
    )
    assert meta.get_all("Provides-Extra") == ["dev"]


def test_the_installed_package_finds_its_weights_from_any_folder(built: tuple[Path, Path], tmp_path: Path) -> None:
    site = tmp_path / "site"
    with zipfile.ZipFile(built[0]) as z:
        z.extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = (
        "import detector, detector.inference as i; from pathlib import Path; "
        "d = i.Detector.load(device='cpu'); "
        "print(Path(detector.__file__).parent, i.DEFAULT_WEIGHTS, d.imgsz, len(d.categories), d.backend)"
    )
    env = {**os.environ, "PYTHONPATH": str(site), "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=elsewhere, env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-3000:]
    package, weights, *rest = done.stdout.split(" ", 2)
    assert Path(package) == site / "detector"
    assert Path(weights) == site / "detector" / "weights" / "best.pt"
    assert rest == ["(640, 480) 2 onnx\n"]

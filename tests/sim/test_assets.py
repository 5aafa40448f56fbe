from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim import assets


def test_the_cache_is_where_the_environment_says(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("TIDYBOT_CACHE", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG specification ignores relative paths
    assert assets.cache_dir() == tmp_path / "home" / ".cache" / "tidybot"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert assets.cache_dir() == tmp_path / "xdg" / "tidybot"
    monkeypatch.setenv("TIDYBOT_CACHE", str(tmp_path / "mine"))
    assert assets.cache_dir() == tmp_path / "mine"


def test_a_texture_is_drawn_once_into_the_cache_and_read_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TIDYBOT_CACHE", str(tmp_path))
    path = assets.texture_path("metal")
    assert path == tmp_path / assets.TEXTURE_CACHE / "metal.png" and path.is_file()
    stamp = path.stat().st_mtime_ns
    assert assets.texture_path("metal").stat().st_mtime_ns == stamp  # reused, not redrawn
    np.testing.assert_array_equal(assets.load_texture("metal"), assets.brushed_metal_texture())
    with pytest.raises(ValueError, match="unknown texture 'gold'"):
        assets.texture_path("gold")


def test_a_cache_that_cannot_be_written_says_how_to_move_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("TIDYBOT_CACHE", str(tmp_path / "file" / "cache"))
    with pytest.raises(OSError, match="texture cache: .* is a file, not a folder; set TIDYBOT_CACHE"):
        assets.texture_path("metal")


def test_export_writes_meshes_and_textures_into_the_folder_asked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("TIDYBOT_CACHE", str(tmp_path / "cache"))
    written = assets.export_assets(tmp_path / "out")
    names = sorted(p.relative_to(tmp_path / "out").as_posix() for p in written)
    wood = [f"textures/wood_{k}.png" for k in range(assets.TEXTURE_VARIANTS)]
    assert names == sorted(["meshes/bin.obj", "meshes/clamp.obj", "meshes/rail.obj", "textures/metal.png", *wood])
    assert (tmp_path / "out" / "textures" / "metal.png").read_bytes() == assets.texture_path("metal").read_bytes()

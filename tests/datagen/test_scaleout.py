"""Ray scale-out: a local Ray instance produces the very dataset the local pool does."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from datagen.__main__ import main
from datagen.config import SPLIT_NAMES
from datagen.generate import DatasetError, generate
from datagen.scaleout import check_address, ray_executor

from .conftest import SMALL


@pytest.mark.slow
def test_ray_gives_the_same_labels_and_images_as_the_local_pool(small_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "ray"
    generate(SMALL, out, workers=2, executor=ray_executor("local"))
    for split in SPLIT_NAMES:
        a = json.loads((out / "annotations" / f"{split}.json").read_text())
        b = json.loads((small_dataset / "annotations" / f"{split}.json").read_text())
        assert a == b
        for im in a["images"]:
            assert (out / im["file_name"]).read_bytes() == (small_dataset / im["file_name"]).read_bytes()


@pytest.mark.parametrize("address", ["nonsense", "host:notaport", "ray://:10001"])
def test_malformed_addresses_are_refused(address: str) -> None:
    with pytest.raises(DatasetError, match="is not local, auto, HOST:PORT"):
        check_address(address)


def test_an_unreachable_cluster_is_a_one_line_error_with_status_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code = main(["--out", str(tmp_path / "o"), "--scenes", "1", "--ray", "127.0.0.1:1"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "cannot reach a Ray cluster" in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_an_unknown_renderer_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = main(["--out", str(tmp_path / "o"), "--scenes", "1", "--renderer", "blender"])
    assert code == 2
    assert "--renderer 'blender' is not available" in capsys.readouterr().err

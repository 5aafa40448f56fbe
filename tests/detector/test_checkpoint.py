from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from dataset import Category
from detector.__main__ import main
from detector.checkpoint import load_checkpoint, make_checkpoint, net_from_checkpoint
from detector.config import DetectorError, ModelConfig, PostprocessConfig
from detector.inference import Detector
from detector.model import YoloNet

CATS = (Category(3, "clamp_on_rail"), Category(7, "clamp_off_rail"))


def save(path: Path, net: YoloNet, cats=CATS, **changes) -> Path:
    ckpt = make_checkpoint(net, net.state_dict(), cats, (128, 96), PostprocessConfig())
    ckpt.update(changes)
    torch.save(ckpt, path)
    return path


def test_round_trip_keeps_weights_and_classes(tmp_path: Path) -> None:
    net = YoloNet(dataclasses.replace(ModelConfig(), head_width=32), 2)
    path = save(tmp_path / "w.pt", net)
    again = net_from_checkpoint(load_checkpoint(path), str(path))
    assert again.config.head_width == 32
    for k, v in net.state_dict().items():
        assert torch.equal(v, again.state_dict()[k])
    det = Detector.load(path, "cpu")
    assert det.categories == CATS and det.imgsz == (128, 96)


def test_weights_of_another_architecture_are_named(tmp_path: Path) -> None:
    small = YoloNet(dataclasses.replace(ModelConfig(), widths=(16, 32, 48, 96, 128)), 2)
    path = save(tmp_path / "w.pt", small, model_config=dataclasses.asdict(ModelConfig()))
    with pytest.raises(DetectorError, match=r"differ in shape \(first backbone\.stages\.3\.0\.conv\.weight"):
        Detector.load(path)
    three = YoloNet(ModelConfig(), 3)
    path = save(tmp_path / "c.pt", three)  # 3 class outputs, 2 categories listed
    with pytest.raises(DetectorError, match="head.cls_out.0.weight"):
        Detector.load(path)
    path = save(tmp_path / "f.pt", small, model_config={**dataclasses.asdict(ModelConfig()), "depth_multiple": 0.33})
    with pytest.raises(DetectorError, match="unknown fields"):
        Detector.load(path)


def test_foreign_and_broken_files_are_refused(tmp_path: Path) -> None:
    torch.save(torch.nn.Conv2d(3, 3, 1), tmp_path / "module.pt")  # a pickled module (another program's format)
    with pytest.raises(DetectorError, match="pickles classes of another program"):
        load_checkpoint(tmp_path / "module.pt")
    torch.save({"model": {}}, tmp_path / "plain.pt")
    with pytest.raises(DetectorError, match="format: None"):
        load_checkpoint(tmp_path / "plain.pt")
    good = save(tmp_path / "good.pt", YoloNet(ModelConfig(), 2))
    (tmp_path / "cut.pt").write_bytes(good.read_bytes()[:5000])
    with pytest.raises(DetectorError, match="not a readable"):
        load_checkpoint(tmp_path / "cut.pt")
    with pytest.raises(DetectorError, match="does not exist"):
        load_checkpoint(tmp_path / "none.pt")


def test_class_list_mismatch_with_the_data_is_an_error(toy_data: Path, tmp_path: Path, capsys) -> None:
    other = (Category(1, "clamp_on_rail"), Category(2, "clamp_off_rail"))
    path = save(tmp_path / "w.pt", YoloNet(ModelConfig(), 2), cats=other)
    code = main(["eval", "--weights", str(path), "--data", str(toy_data), "--split", "val", "--plots", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "category mismatch" in err[0] and "1:clamp_on_rail" in err[0] and "3:clamp_on_rail" in err[0]


def test_atomic_writes_leave_no_temporary_and_normal_permissions(tmp_path: Path) -> None:
    import os

    from common.files import write_text_atomic
    from detector.checkpoint import atomic_torch_save

    write_text_atomic(tmp_path / "a.txt", "one")
    write_text_atomic(tmp_path / "a.txt", "two")
    atomic_torch_save(tmp_path / "b.pt", {"x": torch.ones(2)})
    assert (tmp_path / "a.txt").read_text() == "two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.pt"]
    umask = os.umask(0)
    os.umask(umask)
    for name in ("a.txt", "b.pt"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~umask

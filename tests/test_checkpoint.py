import os
import pickle
import zipfile

import numpy as np
import pytest
import torch

from models.checkpoint import FORMAT_VERSION, ModelFileError, load_model, model_record, read_record, save_model
from models.nets import DriveNet
from tests.conftest import run_main


def test_round_trip_gives_identical_outputs(tiny_model):
    net, rec = load_model(tiny_model)
    assert rec["arch"] == "cnn_dncp_v2" and rec["time_unit"] == "frame"
    assert rec["preprocess"]["name"] == "udacity_yuv" and rec["provenance"]["source"] == "test"
    torch.manual_seed(0)
    original = DriveNet("cnn_dncp_v2").eval()
    x = torch.rand(2, 3, 66, 200, 3) * 255
    assert torch.equal(net(x)[0], original(x)[0])
    assert net.wirings == original.wirings


def test_never_overwrites(tiny_model):
    with pytest.raises(FileExistsError):
        save_model(tiny_model, DriveNet("cnn"))
    save_model(tiny_model, DriveNet("cnn"), overwrite=True)
    assert read_record(tiny_model)["arch"] == "cnn"


class Boom:
    def __reduce__(self):
        return (os.system, (f"touch {os.environ['BIDIL_MARKER']}",))


def bad_files(tmp_path, tiny_model):
    """Each a model file that must be refused: (name, path)."""
    marker = tmp_path / "code-ran"
    os.environ["BIDIL_MARKER"] = str(marker)
    files = {}
    files["pickle-with-code"] = tmp_path / "evil.pt"
    torch.save({"format": "bidil-drive/model", "payload": Boom()}, files["pickle-with-code"])
    files["raw-pickle"] = tmp_path / "raw.pt"
    files["raw-pickle"].write_bytes(pickle.dumps(Boom()))
    data = tiny_model.read_bytes()
    files["truncated"] = tmp_path / "truncated.pt"
    files["truncated"].write_bytes(data[: len(data) // 2])
    files["foreign-bytes"] = tmp_path / "foreign.pt"
    files["foreign-bytes"].write_bytes(np.random.default_rng(0).bytes(5000))
    files["foreign-torch"] = tmp_path / "tensor.pt"
    torch.save({"weights": torch.zeros(3)}, files["foreign-torch"])
    rec = model_record(DriveNet("cnn"))
    rec["arch"] = "cnn_dncp_v2"  # another architecture's weights
    files["other-arch"] = tmp_path / "other.pt"
    torch.save(rec, files["other-arch"])
    rec = model_record(DriveNet("cnn"))
    rec["format_version"] = FORMAT_VERSION + 1
    files["other-version"] = tmp_path / "v2format.pt"
    torch.save(rec, files["other-version"])
    files["missing"] = tmp_path / "nope.pt"
    return marker, files


EXPECT = {"pickle-with-code": "refused", "raw-pickle": "refused|not a readable", "truncated": "truncated",
          "foreign-bytes": "not a readable",
          "foreign-torch": "not a bidil-drive model", "other-arch": "do not fit", "other-version": "version",
          "missing": "no such"}


def test_bad_model_files_are_refused_without_running_code(tmp_path, tiny_model):
    marker, files = bad_files(tmp_path, tiny_model)
    for name, path in files.items():
        with pytest.raises(ModelFileError, match=EXPECT[name]) as e:
            load_model(path)
        assert "\n" not in str(e.value), name
    assert not marker.exists(), "unpickling ran code"


def test_every_command_exits_2_with_one_line(tmp_path, tiny_model, capsys):
    """bidil-predict's main in this process, every bad kind (the console script: test_reliability)."""
    from models.cli import predict_main

    marker, files = bad_files(tmp_path, tiny_model)
    img = tmp_path / "x.jpg"
    import cv2
    cv2.imwrite(str(img), np.zeros((160, 320, 3), dtype=np.uint8))
    for name, path in files.items():
        code, err = run_main(predict_main, [str(path), str(img)], capsys)
        assert code == 2, (name, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (name, err)
    assert not marker.exists()


def test_saved_file_is_a_plain_zip_of_data(tiny_model):
    assert zipfile.is_zipfile(tiny_model)
    torch.load(tiny_model, weights_only=True)  # loads with the safe loader alone

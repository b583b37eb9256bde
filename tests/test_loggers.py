"""Loggers (aicsm_jax.loggers, ``run --log``): what each wrote, read back.

The CSV rows with the csv module, TensorBoard's scalars from its event file
(TFRecord framing, tensorboardX's Event protobuf), W&B's offline run from its
``.wandb`` transaction log (LevelDB log framing, wandb's Record protobuf);
every value against the study's own results.
"""

import csv
import json
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from aicsm_jax import cli, loggers
from aicsm_jax.study import load_results

N_UPDATES = 2
RUN = ["run", "--task", "toy", "--seeds", "2", "--updates", str(N_UPDATES)]
RUN += ["--init-updates", "2", "--rollouts", "4", "--chunk", "1"]
RUN += ["--gp-steps", "5", "--gp-restarts", "1", "--quiet", "--no-compile-cache"]
METRICS = ("sp_exp", "sp_exp_std", "sp_lin", "success_rate", "rollouts")


def _expected(out: Path) -> dict[str, np.ndarray]:
    """``sp_exp`` -> (N_UPDATES,) per-seed means from results.npz."""
    res = load_results(out)
    exp = {}
    for m in METRICS:
        fn = np.std if m.endswith("_std") else np.mean
        exp[m] = fn(res[m.removesuffix("_std")], axis=0)
    return exp


def _tfrecords(path: Path):
    """The payloads of a TFRecord file (TensorBoard's event file)."""
    data, o = path.read_bytes(), 0
    while o < len(data):
        (n,) = struct.unpack("<Q", data[o : o + 8])
        yield data[o + 12 : o + 12 + n]  # length, its CRC, payload, its CRC
        o += 16 + n


def _tensorboard_scalars(logdir: Path) -> dict[str, dict[int, float]]:
    from tensorboardX.proto import event_pb2

    (path,) = logdir.glob("events.out.tfevents.*")
    scalars: dict[str, dict[int, float]] = {}
    for payload in _tfrecords(path):
        ev = event_pb2.Event.FromString(payload)
        for v in ev.summary.value:
            scalars.setdefault(v.tag, {})[ev.step] = v.simple_value
    return scalars


def _wandb_records(path: Path):
    """The records of a ``.wandb`` file: a 7-byte header (":W&B", magic,
    version), then LevelDB log blocks of 32 KiB whose chunks carry a CRC (4
    bytes), a length (2) and a type (1: full, 2: first, 3: middle, 4: last)."""
    from wandb.proto import wandb_internal_pb2 as pb

    data = path.read_bytes()
    assert data[:4] == b":W&B", data[:7]
    block, o, parts = 32768, 7, []
    while o + 7 <= len(data):
        if block - o % block < 7:  # too little room left for a chunk header
            o += block - o % block
            continue
        n, kind = struct.unpack("<HB", data[o + 4 : o + 7])
        if n == 0 and kind == 0:  # zero padding at the end of a block
            o += block - o % block
            continue
        parts.append(data[o + 7 : o + 7 + n])
        o += 7 + n
        if kind in (1, 4):
            yield pb.Record.FromString(b"".join(parts))
            parts = []


def _wandb_history(wandb_dir: Path) -> tuple[dict, dict[str, dict[int, float]]]:
    (path,) = wandb_dir.glob("wandb/offline-run-*/run-*.wandb")
    config, history = {}, {}
    for rec in _wandb_records(path):
        kind = rec.WhichOneof("record_type")
        if kind == "run":
            config.update(
                {i.key: json.loads(i.value_json) for i in rec.run.config.update}
            )
        elif kind == "history":
            row = {
                i.key or "/".join(i.nested_key): i.value_json for i in rec.history.item
            }
            u = int(json.loads(row["update"]))
            for k, v in row.items():
                history.setdefault(k, {})[u] = json.loads(v)
    return config, history


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    pytest.importorskip("tensorboardX")
    pytest.importorskip("wandb")
    tmp = tmp_path_factory.mktemp("logged")
    out, wandb_dir = tmp / "study", tmp / "wandb_dir"
    mp = pytest.MonkeyPatch()
    mp.setenv("WANDB_MODE", "offline")
    mp.setenv("WANDB_DIR", str(wandb_dir))
    mp.setenv("WANDB_SILENT", "true")
    try:
        argv = [*RUN, "--log", "csv,tensorboard", "--log", "wandb", "--out", str(out)]
        assert cli.main(argv) == 0
    finally:
        mp.undo()
    return out, wandb_dir, _expected(out)


def test_csv_rows_are_the_per_seed_means_of_every_update(logged):
    out, _, exp = logged
    with open(out / loggers.CSV_FILE, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["update"]) for r in rows] == list(range(1, N_UPDATES + 1))
    for k, values in exp.items():
        got = [float(r[k]) for r in rows]
        np.testing.assert_allclose(got, values, rtol=1e-6, err_msg=k)


def test_tensorboard_event_file_holds_the_scalars(logged):
    out, _, exp = logged
    scalars = _tensorboard_scalars(out / loggers.TENSORBOARD_DIR)
    for k, values in exp.items():
        assert sorted(scalars[k]) == list(range(1, N_UPDATES + 1)), k
        got = [scalars[k][u] for u in range(1, N_UPDATES + 1)]
        np.testing.assert_allclose(got, values, rtol=1e-6, err_msg=k)  # float32


def test_wandb_offline_run_holds_the_history_and_the_spec(logged):
    out, wandb_dir, exp = logged
    config, history = _wandb_history(wandb_dir)
    assert config["task"] == "toy"
    assert config["learner"]["n_updates"] == N_UPDATES
    for k, values in exp.items():
        assert sorted(history[k]) == list(range(1, N_UPDATES + 1)), k
        got = [history[k][u] for u in range(1, N_UPDATES + 1)]
        np.testing.assert_allclose(got, values, rtol=1e-6, err_msg=k)


def test_csv_logger_keeps_earlier_rows_and_replaces_a_rerun_update(tmp_path):
    path = tmp_path / "log.csv"
    first = loggers.CSVLogger(path)
    first(1, {"sp_exp": 0.1})
    first(2, {"sp_exp": 0.2})
    # resumed after update 1: update 2 runs again, a joint study's parts apart
    again = loggers.CSVLogger(path)
    again(2, {"a": {"sp_exp": 0.25}})
    again(2, {"b": {"sp_exp": 0.5}})
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["update"] for r in rows] == ["1", "2"]
    assert rows[0] == {"update": "1", "sp_exp": "0.1", "a/sp_exp": "", "b/sp_exp": ""}
    assert rows[1] == {
        "update": "2",
        "sp_exp": "0.2",
        "a/sp_exp": "0.25",
        "b/sp_exp": "0.5",
    }
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically
    # a study started afresh in the folder (not resumed) starts the file afresh
    log = loggers.Loggers.named(["csv"], tmp_path, resume=False)
    log(1, {"sp_exp": 0.3})
    assert path.read_text() == "update,sp_exp\n1,0.3\n"


def test_a_missing_extra_is_one_line_before_the_study_runs(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # import fails
    out = tmp_path / "study"
    with pytest.raises(SystemExit) as e:
        cli.main([*RUN, "--log", "csv,tensorboard", "--out", str(out)])
    msg = str(e.value)
    assert msg == (
        "error: the tensorboard logger needs tensorboardX, which is not installed: "
        "pip install 'aicsm-jax[tensorboard]'"
    )
    assert not out.exists()  # refused before anything was written
    with pytest.raises(loggers.MissingExtraError, match=r"aicsm-jax\[tensorboard\]"):
        loggers.TensorBoardLogger(tmp_path)


def test_log_flag_takes_names_repeated_or_comma_separated(capsys):
    p = cli.build_parser()
    args = p.parse_args(["run", "--out", "x", "--log", "csv", "--log", "wandb,csv"])
    assert args.log == [("csv",), ("wandb", "csv")]
    assert p.parse_args(["run", "--out", "x"]).log == []
    with pytest.raises(SystemExit):
        p.parse_args(["run", "--out", "x", "--log", "mlflow"])
    assert "--log takes one or more of" in capsys.readouterr().err
    assert list(loggers.NAMES) == cli.LOGGERS
    with pytest.raises(ValueError, match="loggers are"):
        loggers.Loggers.named(["mlflow"], "x")

"""``cdi.signal: sensor`` and ``drives.torque_sensor`` refused as bad input — exit code 2 and one
line naming the file, the key and what was expected: no sensors, gains that do not fit, drives
whose object dictionary cannot map the sensor's input, a model trained on the other signal."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from safehrc.cli import main
from safehrc.config import PROJECT_ROOT
from safehrc.drivers.od import DEFAULT_DCF

SCENARIO = PROJECT_ROOT / "config/scenarios/thesis-observer-sin-nodist.yaml"
SENSOR = {"enabled": True, "index": 0x3160, "subindex": 1, "nm_per_volt": [10, 10, 10]}


def _config(tmp_path: Path, name: str, edit) -> Path:
    data = yaml.safe_load((PROJECT_ROOT / "config" / name).read_text())
    data["drives"]["dcf"] = str(PROJECT_ROOT / data["drives"]["dcf"])
    data["cdi"]["model"] = str(PROJECT_ROOT / data["cdi"]["model"])
    edit(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _sim_exit(capsys, config: Path) -> tuple[int, str]:
    out = config.parent / "out"
    code = main(
        [
            "sim",
            "--config",
            str(config),
            "--scenario",
            str(SCENARIO),
            "--out",
            str(out),
            "--no-plots",
        ]
    )
    return code, capsys.readouterr().err


def _dcf_without_mappable_input(tmp_path: Path) -> Path:
    text = DEFAULT_DCF.read_text(encoding="latin-1")
    head, _, tail = text.partition("[3160sub1]")
    body, sep, rest = tail.partition("[3160sub2]")
    path = tmp_path / "epos4-no-analog-pdo.dcf"
    path.write_text(
        head + "[3160sub1]" + body.replace("PDOMapping=1", "PDOMapping=0") + sep + rest,
        encoding="latin-1",
    )
    return path


CASES = [
    (
        "the sensor signal without sensors",
        "planar3.yaml",
        lambda d, _: d["cdi"].update(signal="sensor"),
        "cdi.signal",
        "expected estimate, or drives.torque_sensor.enabled: true, got 'sensor'",
    ),
    (
        "a gain per joint",
        "planar3.yaml",
        lambda d, _: d["drives"].update(torque_sensor={**SENSOR, "nm_per_volt": [10, 10]}),
        "drives.torque_sensor.nm_per_volt",
        "3",
    ),
    (
        "a zero gain",
        "planar3.yaml",
        lambda d, _: d["drives"].update(torque_sensor={**SENSOR, "nm_per_volt": [10, 0, 10]}),
        "drives.torque_sensor.nm_per_volt[1]",
        "a finite non-zero gain",
    ),
    (
        "drives that cannot map the sensor's input",
        "planar3-jts.yaml",
        lambda d, tmp: d["drives"].update(dcf=str(_dcf_without_mappable_input(tmp))),
        "cdi.signal",
        "map a joint torque sensor's input 0x3160:01 into a PDO (the object dictionary "
        "{dcf}: its 0x3160:01 (Analog input 1 voltage) is not PDO-mappable), got 'sensor'",
    ),
    (
        "an object the drives do not have",
        "planar3-jts.yaml",
        lambda d, _: d["drives"]["torque_sensor"].update(index=0x2FFF, subindex=0),
        "cdi.signal",
        "vendor/maxon/epos4_50_15_node1.dcf: it has no object 0x2FFF:00), got 'sensor'",
    ),
    (
        "the sensors mapped for recording only, on drives that cannot",
        "planar3.yaml",
        lambda d, tmp: d["drives"].update(
            dcf=str(_dcf_without_mappable_input(tmp)), torque_sensor=SENSOR
        ),
        "drives.torque_sensor.index",
        "is not PDO-mappable), got '0x3160:01'",
    ),
    (
        "an estimate model for the sensor signal",
        "planar3-jts.yaml",
        lambda d, _: d["cdi"].update(model=str(PROJECT_ROOT / "config/cdi_model.npz")),
        "cdi.model",
        "expected a model trained on the sensor signal (cdi.signal), got ",
    ),
    (
        "a sensor model for the estimate signal",
        "planar3.yaml",
        lambda d, _: d.update(
            cdi={**d["cdi"], "model": str(PROJECT_ROOT / "config/cdi_model_sensor.npz")},
            drives={**d["drives"], "torque_sensor": SENSOR},
        ),
        "cdi.model",
        "expected a model trained on the estimate signal (cdi.signal), got ",
    ),
]


@pytest.mark.parametrize(
    ("label", "name", "edit", "key", "expected"), CASES, ids=[c[0] for c in CASES]
)
def test_refused_with_exit_2_and_one_line(tmp_path, capsys, label, name, edit, key, expected):
    path = _config(tmp_path, name, lambda d: edit(d, tmp_path))
    code, err = _sim_exit(capsys, path)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert f"{path}: {key}: expected " in lines[0], lines[0]
    dcf = yaml.safe_load(path.read_text())["drives"]["dcf"]
    assert expected.format(dcf=dcf) in lines[0], lines[0]
    assert "Traceback" not in err


def test_the_shipped_models_say_their_signal() -> None:
    from safehrc.diagnosis.classifier import read_npz
    from safehrc.diagnosis.online import model_signal

    assert model_signal(read_npz(PROJECT_ROOT / "config/cdi_model.npz")[1]) == "estimate"
    assert model_signal(read_npz(PROJECT_ROOT / "config/cdi_model_sensor.npz")[1]) == "sensor"

"""`rdip excite` -> `rdip record` -> `rdip identify` on the simulated rig, through the CLI."""

from __future__ import annotations

import pytest

from rdip.core.params import Params
from support import PENDULUM_1, rdip_command


def test_record_then_identify_recovers_pendulum_1(tmp_path):
    cmds, rec, out = tmp_path / "decay.csv", tmp_path / "rec1.csv", tmp_path / "p1.toml"
    assert rdip_command("excite", "free-decay", "--duration", "8", "--out", str(cmds)) == 0
    truth = Params().replace(Ixx1=1.1e-3, c1=3e-6)
    truth_file = tmp_path / "truth.toml"
    truth.to_toml(truth_file)
    assert (
        rdip_command(
            "record", str(cmds), "--pendulum", "1", "--params", str(truth_file), "--out", str(rec)
        )
        == 0
    )
    assert rec.read_text().splitlines()[-1].count(",") == 2  # t,theta,alpha: no beta column
    assert (
        rdip_command(
            "identify",
            str(rec),
            *PENDULUM_1,
            "--out",
            str(out),
        )
        == 0
    )
    est = Params.from_toml(out)
    assert est.Ixx1 == pytest.approx(truth.Ixx1, rel=1e-3)
    assert est.c1 == pytest.approx(truth.c1, rel=0.05)


def test_record_refuses_to_overwrite(tmp_path):
    cmds, rec = tmp_path / "d.csv", tmp_path / "r.csv"
    rdip_command("excite", "free-decay", "--duration", "2", "--out", str(cmds))
    rec.write_text("keep me")
    from rdip.core.errors import RdipError

    with pytest.raises(RdipError, match="exists"):
        rdip_command("record", str(cmds), "--pendulum", "1", "--out", str(rec))
    assert rec.read_text() == "keep me"

"""The issue's acceptance, literally: `rdip virtual-rig --port pty|udp://127.0.0.1:0 --lockstep
--link F &` then `rdip hil --port "$(cat F)" --out DIR`, two processes, the 65 s tour:
DIR/summary.json says 12/12 in the format of `rdip run`'s; a rig with the wrong CPR is refused
with one line and exit code 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rdip.experiment.records import layout as rf
from rdip.experiment.records.run import open_run
from support import rdip_process, wait_for_file


def _address(link: Path, proc) -> str:
    """What `while [ ! -s F ]; do sleep 0.1; done; cat F` gives."""
    return wait_for_file(link, proc, timeout=60.0)


@pytest.mark.slow
@pytest.mark.parametrize("port", ["pty", "udp://127.0.0.1:0"])
def test_the_tour_over_a_link_to_the_virtual_rig(port, tmp_path, solve_cache):
    link, out = tmp_path / "rig.link", tmp_path / "hil"
    rig = rdip_process("virtual-rig", "--port", port, "--lockstep", "--link", str(link))
    try:
        address = _address(link, rig)
        host = rdip_process(
            "hil", "--port", address, "--out", str(out), "--cache", str(solve_cache)
        )
        stdout, stderr = host.communicate(timeout=900)
        assert host.returncode == 0, stderr
        _, rig_err = rig.communicate(timeout=60)
    finally:
        rig.kill()
    assert rig.returncode == 0, rig_err  # the host disabled it after the tour
    assert "the host disabled the rig" in rig_err
    assert not link.exists()  # the rig removes its link file at exit
    summary = json.loads((out / rf.SUMMARY).read_text())
    assert summary["success"] and sum(t["success"] for t in summary["transitions"]) == 12
    assert summary["plant"] == "hil" and summary["fault"] is None
    run_summary_keys = {"gains", "success", "profile", "seed", "fault", "transitions", "timings"}
    assert run_summary_keys <= set(summary)  # rdip run's format, plus the link's figures
    assert summary["link"]["frames_lost"] == 0 and summary["link"]["stop"] is None
    assert open_run(out).n_succeeded == 12
    assert "12/12 transitions succeeded" in stdout


@pytest.mark.slow  # ~25 s: a virtual rig and the host's whole design
def test_a_rig_with_the_wrong_cpr_is_refused_with_one_line(tmp_path, solve_cache):
    link, out = tmp_path / "rig.link", tmp_path / "hil"
    rig = rdip_process(
        "virtual-rig", "--port", "udp://127.0.0.1:0", "--lockstep", "--link", str(link),
        "--cpr", "20000,8192,2048",
    )  # fmt: skip
    try:
        address = _address(link, rig)
        host = rdip_process(
            "hil", "--port", address, "--out", str(out), "--cache", str(solve_cache)
        )
        _, stderr = host.communicate(timeout=900)
        _, rig_err = rig.communicate(timeout=60)
    finally:
        rig.kill()
    assert host.returncode == 2
    lines = stderr.strip().splitlines()
    assert lines[-1].startswith("rdip: error: udp://127.0.0.1:")
    assert "handshake refused: encoder CPR" in lines[-1] and "Traceback" not in stderr
    assert not out.exists()  # nothing flew, nothing is written
    assert rig.returncode == 3 and "CPR" in rig_err

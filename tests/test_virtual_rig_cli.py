"""`rdip virtual-rig` end to end: in a subprocess over a pty (a host talks to it, DISABLE ->
exit 0, the link file removed, stats and log written) and over UDP (a refused host -> exit 3);
bad options and an existing --link -> one-line errors."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from rdip.cli.main import main
from rdip.link import messages as m
from support import Host, rdip_process, wait_for_file

# ---- the command line -------------------------------------------------------------------------


def test_cli_serves_a_host_over_a_pty_and_exits_0_on_disable(tmp_path):
    link, stats, log = tmp_path / "rig.link", tmp_path / "stats.json", tmp_path / "log.csv"
    proc = rdip_process(
        "virtual-rig", "--port", "pty", "--lockstep", "--link", str(link), "--seed", "0",
        "--stats", str(stats), "--log", str(log), "--hello-timeout", "30",
    )  # fmt: skip
    try:
        path = wait_for_file(link, proc)
        assert path.startswith("/dev/pts/") and os.path.exists(path)
        host = Host(path)
        host.hello()
        for k in range(100):
            assert host.sample().seq == k
            host.command(k, 0.0, m.MODE_RUN if k < 99 else m.MODE_DISABLE)
        assert host.sample().status & m.ST_DISABLED
        host.close()
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert not link.exists()  # removed at exit
    lines = err.strip().splitlines()
    assert lines[0].startswith("rdip virtual-rig: ready on /dev/pts/")
    assert "101 samples, 100 commands received, 0 missed, 0 bad frames" in err
    doc = json.loads(stats.read_text())
    assert (doc["exit_code"], doc["samples"], doc["seed"], doc["profile"]) == (0, 101, 0, "rig")
    rows = np.loadtxt(log, delimiter=",", skiprows=1)
    assert rows.shape == (101, 14)
    assert log.read_text().startswith("t,theta,alpha,beta,theta_dot")


def test_cli_refuses_a_mismatched_host_with_exit_3(tmp_path):
    link = tmp_path / "rig.link"
    proc = rdip_process(
        "virtual-rig", "--port", "udp://127.0.0.1:0", "--link", str(link),
        "--cpr", "20000,8192,2048", "--hello-timeout", "30",
    )  # fmt: skip
    try:
        address = wait_for_file(link, proc)
        assert address.startswith("udp://127.0.0.1:") and not address.endswith(":0")
        host = Host(address)
        assert host.hello().verdict == m.BAD_CPR
        host.close()
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 3, err
    assert "refused the host's HELLO: encoder CPR" in err
    assert not link.exists()


def _main(argv) -> int:
    """main()'s exit code, also when argparse refuses an option (SystemExit)."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


@pytest.mark.parametrize(
    "args, words",
    [
        (["--port", "tcp://127.0.0.1:5"], "expected a device path or udp://HOST:PORT"),
        (["--port", "/dev/ttyACM0"], "expected 'pty' or udp://HOST:PORT"),
        (["--port", "udp://127.0.0.1:70000"], "PORT in 0..65535"),
        (["--port", "udp://10.1.2.3:0"], "not a loopback address"),
        (["--cpr", "20000,8192"], "three counts per revolution"),
        (["--log", "LOG.txt"], ".npz or .csv"),
        (["--profile", "wobbly"], "profile"),
    ],
)
def test_cli_bad_options_are_one_line_errors(tmp_path, capsys, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    assert _main(["virtual-rig", "--link", "rig.link", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdip: error:") and words in err and err.count("\n") == 1
    assert not (tmp_path / "rig.link").exists()


def test_cli_refuses_an_existing_link_file(tmp_path, capsys):
    link = tmp_path / "rig.link"
    link.write_text("mine\n")
    assert _main(["virtual-rig", "--link", str(link)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdip: error:") and "exists (use --force" in err
    assert link.read_text() == "mine\n"

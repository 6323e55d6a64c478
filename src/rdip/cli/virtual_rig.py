"""`rdip virtual-rig`: a process that behaves like the hardware, for the host to fly over a
pseudo-terminal or UDP (rdip.link.virtual_rig)."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
from pathlib import Path

from rdip.cli.common import (
    add_catalogue,
    add_params,
    add_plant,
    check_out_file,
    command,
    integer,
    load_params,
    real,
    say,
    seed_int,
)

seconds = real(0.0, 3600.0, "s", lo_open=True)


def cpr_triple(text: str) -> tuple[int, int, int]:
    """argparse `type=`: three comma-separated counts per revolution (theta, alpha, beta)."""
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(1 <= v < 2**31 for v in vals):
        raise argparse.ArgumentTypeError(
            f"expected three counts per revolution like 20000,8192,4096, got {text!r}"
        )
    return vals


def cmd_virtual_rig(args) -> int:
    """a simulated rig behind the wire protocol, in real time or in lockstep with the host

    Simulate the rig (built-in or MuJoCo plant, any profile; --seed, --params and --catalogue
    as for `rdip run`, so `rdip virtual-rig --seed 0` pairs with `rdip run --seed 0`), speak
    the protocol on --port, quantise the encoders and run the rig's own watchdog. Once ready
    for the host, the device path (pty) or udp://127.0.0.1:PORT is written to --link (removed
    at exit). Exit codes: 0 the host disabled the rig; 3 the host's HELLO was refused; 4 a stop
    (watchdog, arm limit, host BRAKE) came to rest and no valid command came for --idle-exit
    seconds; 5 no host came (--hello-timeout); 2 a bad option.
    """
    from rdip.core.errors import RdipError
    from rdip.core.fileio import atomic_write_text
    from rdip.link.rig_port import open_rig_port
    from rdip.link.rig_record import LOG_SUFFIXES, write_log
    from rdip.link.virtual_rig import VirtualRig
    from rdip.rig.plant import get_profile

    inputs = (args.params, args.catalogue)
    link_file = check_out_file(args.link, args, inputs)
    outs = [Path(p) for p in (args.stats, args.log) if p]
    for p in outs:
        check_out_file(p, args, inputs)
    if args.log and Path(args.log).suffix not in LOG_SUFFIXES:
        raise RdipError(f"{args.log}: --log must end in {' or '.join(LOG_SUFFIXES)}")
    if len({p.resolve() for p in [link_file, *outs]}) != 1 + len(outs):
        raise RdipError("--link, --stats and --log must be different files")
    from rdip.feedforward.catalogue import load_catalogue

    profile = get_profile(args.profile)
    params, catalogue = load_params(args.params), load_catalogue(args.catalogue)
    link = open_rig_port(args.port, args.allow_remote)
    try:
        rig = VirtualRig(
            params,
            catalogue,
            profile,
            args.seed,
            link,
            args.lockstep,
            plant_kind=args.plant,
            watchdog_ms=args.watchdog_ms,
            cpr=args.cpr,
            theta_limit=args.theta_limit,
            u_max=args.u_max,
            lockstep_timeout=args.lockstep_timeout,
            idle_exit=args.idle_exit,
            hello_timeout=args.hello_timeout,
            keep_log=bool(args.log),
            say=lambda msg: say(f"rdip virtual-rig: {msg}"),
        )
    except BaseException:
        link.close()
        raise
    text, own = link.address + "\n", rig.own
    old = signal.signal(signal.SIGTERM, lambda *_: rig.request_stop())  # end cleanly
    try:
        atomic_write_text(link_file, text)  # only now: the rig is ready for the host
        say(
            f"rdip virtual-rig: ready on {link.address} "
            f"({'lockstep' if args.lockstep else 'real time'}, plant {args.plant}, profile "
            f"'{profile.name}', seed {args.seed}, watchdog {own.watchdog_ms} ms, |theta| <= "
            f"{own.theta_limit:g} rad, |u| <= {own.u_max:g} rad/s^2); address in {link_file}"
        )
        from rdip.link.realtime import realtime

        with realtime(enabled=not args.lockstep) as conditions:
            rep = rig.serve()
        if not args.lockstep:
            say(f"rdip virtual-rig: ran with {conditions}")
    finally:
        link.close()  # serve() closes it too; not if the link file could not be written
        signal.signal(signal.SIGTERM, old)
        with contextlib.suppress(OSError):  # only our own file: another rig may own it now
            if link_file.read_text() == text:
                link_file.unlink()
    say(f"rdip virtual-rig: {rep.reason}")
    say(f"rdip virtual-rig: {rep.stats_line()}")
    if args.stats:
        doc = {
            "address": link.address,
            "plant": args.plant,
            "profile": profile.name,
            "seed": args.seed,
            "params_hash": params.content_hash(),
            **rep.stats(),
        }
        atomic_write_text(Path(args.stats), json.dumps(doc, indent=1) + "\n")
    if args.log:
        write_log(Path(args.log), rep.log)
    return rep.exit_code


def register(sub) -> None:
    from rdip.core.hardware import ENCODER_CPR
    from rdip.rig.plant import PROFILES

    p = command(sub, "virtual-rig", cmd_virtual_rig)
    p.add_argument(
        "--port",
        default="pty",
        metavar="pty|udp://HOST:PORT",
        help="serve on a new pseudo-terminal (default; the host opens its /dev/pts path) or "
        "on UDP (PORT 0: a free one; a loopback HOST unless --allow-remote)",
    )
    p.add_argument(
        "--link",
        metavar="FILE",
        required=True,
        help="written with the device path or udp://127.0.0.1:PORT once the rig is ready for "
        "the host; removed at exit",
    )
    p.add_argument(
        "--force", action="store_true", help="overwrite an existing --link, --stats or --log"
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="wait for each command before the next sample (deterministic); default: real time, "
        "counting the commands the host missed",
    )
    p.add_argument(
        "--lockstep-timeout",
        type=seconds,
        default=2.0,
        metavar="S",
        help="lockstep: wall time without the awaited command after which the link counts as "
        "dropped and the rig runs on in real time (its watchdog stops it) (default 2 s)",
    )
    p.add_argument(
        "--watchdog-ms",
        type=integer(1, 65535),
        default=20,
        metavar="MS",
        help="the rig brakes the arm when no valid command came for this long (default 20 ms)",
    )
    p.add_argument(
        "--idle-exit",
        type=seconds,
        default=5.0,
        metavar="S",
        help="after a stop has come to rest: exit (code 4) once no valid command came for "
        "this long (default 5 s)",
    )
    p.add_argument(
        "--hello-timeout",
        type=seconds,
        default=None,
        metavar="S",
        help="exit (code 5) when no host says HELLO within this time (default: wait)",
    )
    p.add_argument(
        "--cpr",
        type=cpr_triple,
        default=ENCODER_CPR,
        metavar="T,A,B",
        help="the encoders' counts per revolution (default "
        f"{','.join(map(str, ENCODER_CPR))}; another value makes the handshake fail)",
    )
    p.add_argument(
        "--theta-limit",
        type=real(0.0, 100.0, "rad", lo_open=True),
        metavar="RAD",
        help="the rig's own arm-angle stop (default: the catalogue's largest theta limit + 1 rad)",
    )
    p.add_argument(
        "--u-max",
        type=real(0.0, 1e4, "rad/s^2", lo_open=True),
        metavar="U",
        help="the largest arm command the rig applies (default: the profile's actuator limit, "
        "else the catalogue's largest u limit)",
    )
    add_params(p)
    add_catalogue(p)
    p.add_argument(
        "--profile",
        default="rig",
        metavar="{" + ",".join(PROFILES) + "}",
        help="plant profile (default rig). Its computation delay is not the plant's: the link "
        "always gives exactly one sample of delay (a command answers the last sample and "
        "applies from the next one)",
    )
    p.add_argument(
        "--seed",
        type=seed_int,
        default=1,
        help="seed of the plant's parameter mismatch and noise (default 1, as `rdip run`)",
    )
    add_plant(p)
    p.add_argument("--stats", metavar="FILE", help="write the exit reason and counters as JSON")
    p.add_argument(
        "--log",
        metavar="FILE",
        help="write the true-state log (.npz or .csv: t, x_true (7), counts, u_applied, "
        "u_actual, status per sample)",
    )
    p.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a UDP address that is not the loopback (the rig then answers whoever says "
        "HELLO first)",
    )

"""`rdip hil`: fly the tour on a rig over a link (serial port or UDP), clocked by the rig."""

from __future__ import annotations

from pathlib import Path

from rdip.cli.common import (
    add_catalogue,
    add_design,
    add_params,
    add_run_out,
    add_solver_options,
    command,
    integer,
    load_design_arg,
    protected_caches,
    real,
    say,
    solve_inputs,
)


def cmd_hil(args) -> int:
    """hardware in the loop: the tour of `rdip run` flown on a rig over a link

    Solve (or take from the cache) the trajectories and design the gains as `rdip run` does,
    open the link (--port: a serial device such as /dev/ttyACM0, or udp://HOST:PORT), shake
    hands with the rig (protocol version, sample period, encoder CPRs and limits must agree),
    then run the schedule, estimator, controller and supervisor once per SAMPLE the rig sends,
    answering each with its COMMAND. Missing, late, duplicated, out-of-order or corrupt frames
    end the run in a safe stop (the rig brakes the arm to rest, then is disabled). Writes the
    run folder of `rdip run` (from measured data) plus link_timing.json and the latency figure.
    Exit code 1 if a transition fails or the run stopped. docs/reference/protocol.md has the protocol.
    """
    from rdip.core.guards import check_output_folder
    from rdip.experiment.records import layout as rf
    from rdip.experiment.tour.hil import hil_summary_text, plan_for_hil, run_hil, write_hil
    from rdip.link.host import HostTimeouts
    from rdip.link.transport import check_reachable, parse_address

    check_reachable(parse_address(args.port))  # a bad address fails before any solving
    inp = solve_inputs(args)
    out = Path(args.out)
    check_output_folder(out, rf.KIND, args.force, protected_caches(args), _inputs(args))
    timeouts = None
    if args.late_ms is not None or args.lost_ms is not None:
        base = HostTimeouts()
        timeouts = HostTimeouts(
            late_s=(args.late_ms if args.late_ms is not None else 1e3 * base.late_s) / 1e3,
            lost_s=(args.lost_ms if args.lost_ms is not None else 1e3 * base.lost_s) / 1e3,
            stop_s=base.stop_s,
        )
    say(f"rdip hil: {len(inp.catalogue)} transitions over {args.port}")
    plan = plan_for_hil(
        inp.params,
        inp.catalogue,
        inp.settings,
        inp.cache,
        inp.workers,
        progress=say,
        design=load_design_arg(args),
    )
    run = run_hil(
        args.port,
        plan,
        watchdog_ms=args.watchdog_ms,
        connect_timeout=args.connect_timeout,
        timeouts=timeouts,
        progress=say,
    )
    write_hil(out, run, args.force, inp.cache)
    print(hil_summary_text(run))
    print(f"wrote the run record to {out} ({rf.SUMMARY}, {rf.LINK_TIMING}, {rf.REPORT}, ...)")
    return 0 if run.result.success and run.flight.stop is None else 1


def _inputs(args) -> tuple:
    return (args.params, args.catalogue)


def register(sub) -> None:
    p = command(sub, "hil", cmd_hil)
    p.add_argument(
        "--port",
        required=True,
        metavar="DEVICE|udp://HOST:PORT",
        help="the rig's link: a serial device (e.g. /dev/ttyACM0, or the path `rdip "
        "virtual-rig --port pty` writes) or udp://HOST:PORT",
    )
    add_params(p)
    add_catalogue(p)
    add_design(p)
    add_run_out(p)
    p.add_argument(
        "--watchdog-ms",
        type=integer(1, 1000, "a whole number of ms"),
        default=20,
        help="the rig brakes the arm when no valid command arrives for this long (default 20)",
    )
    p.add_argument(
        "--connect-timeout",
        type=real(0, 600, "s", lo_open=True),
        default=10.0,
        help="give up when the rig does not answer the handshake within this time (default 10 s)",
    )
    p.add_argument(
        "--late-ms",
        type=real(0, 60000, "ms", lo_open=True),
        default=None,
        help="a sample later than this after the previous one stops the run (default 20 ms; "
        "2000 ms with a lockstep rig)",
    )
    p.add_argument(
        "--lost-ms",
        type=real(0, 60000, "ms", lo_open=True),
        default=None,
        help="no sample for this long: the link is lost (default 100 ms; 5000 ms lockstep)",
    )
    add_solver_options(p, hidden=True)

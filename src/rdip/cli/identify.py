"""`rdip identify` and `rdip excite`: parameter estimation for a user's own rig.

`register(subparsers)` adds both subcommands to the `rdip` parser; each command function raises
RdipError for anything the user can fix (the CLI prints it as one line, exit code 2).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rdip.cli.common import (
    FORCE_HELP,
    check_out_file,
    command,
    load_params,
    real,
    seed_int,
)
from rdip.core.errors import ParamsError, RdipError

# A pendulum's initial deflection from hanging (record --alpha0, --beta0): at most half a turn.
deflection = real(-math.pi, math.pi, "rad")


def cmd_identify(args) -> int:
    """estimate a pendulum's inertia and friction from a recording

    Fit the reduced model (pendulum 1 alone, or the double pendulum for pendulum 2) to recorded
    encoder angles by output-error least squares, with the measured mass and CoM distance
    fixed: the inertia Ixx, the viscous friction c and, where the record tells them apart, the
    Coulomb friction fc. Write a full parameter file with the estimates, standard errors,
    correlations and fit RMS in [provenance] (docs/reference/identification.md).
    """
    from rdip.core.params import Params
    from rdip.identify.coulomb import identify_with_coulomb
    from rdip.identify.estimate import (
        INVALID,
        arm_input_from_commands,
        arm_input_from_recording,
        identify,
    )
    from rdip.identify.experiments import read_commands
    from rdip.identify.figure import figure_fit
    from rdip.identify.recording import check_hanging, check_motion, parse_cpr, read_recording
    from rdip.identify.reduced import COULOMB_FREE, DEFAULT_FREE, MEASURED_FIELDS, get_model
    from rdip.identify.report import correlation_table, estimate_table, provenance
    from rdip.viz.feedforward import save_figure

    inputs = (args.data, args.params, args.input)
    out = check_out_file(args.out, args, inputs)
    if args.figure:
        if Path(args.figure).resolve() == out.resolve():
            raise RdipError(f"--figure {args.figure}: is the --out file; give two different files")
        check_out_file(args.figure, args, inputs)
    k = args.pendulum
    if args.params:  # RUN/params.toml: checked against its run folder's manifest first
        from rdip.experiment.records.run import check_run_file

        check_run_file(args.params)
    prior = load_params(args.params)
    mass_name, com_name = MEASURED_FIELDS[k]
    try:
        prior = prior.replace(**{mass_name: args.mass, com_name: args.com})
    except ParamsError as e:
        source = args.params or "the paper's rig"
        raise RdipError(
            f"--mass {args.mass:g} and --com {args.com:g} with the parameters of {source}: {e}"
        ) from None
    coulomb: tuple[str, ...] = ()
    if args.free:
        free = tuple(n.strip() for n in args.free.split(",") if n.strip())
        unknown = [n for n in free if n not in Params.names()]
        if unknown:
            raise RdipError(
                f"--free: unknown parameter(s) {', '.join(unknown)} (fields: "
                f"{', '.join(Params.names())})"
            )
    else:
        free, coulomb = DEFAULT_FREE[k], COULOMB_FREE[k]
    rec = read_recording(args.data, parse_cpr(args.cpr))
    model = get_model(k)
    if k == 2 and rec.beta is None:
        raise RdipError(
            f"{args.data}: no beta column; --pendulum 2 fits the double pendulum and needs "
            "t,theta,alpha,beta"
        )
    if k == 1 and rec.beta is not None:
        print(
            "note: the beta column is ignored; --pendulum 1 fits pendulum 1 alone (pendulum 2 "
            "removed, paper section 2.3)"
        )
    check_motion(rec, k)
    check_hanging(rec)
    if args.input:
        t_cmd, u_cmd = read_commands(args.input)
        arm = arm_input_from_commands(rec, t_cmd, u_cmd)
    else:
        arm = arm_input_from_recording(rec)
    print(
        f"identify: {args.data}: {rec.t.size} samples, {rec.duration:.3g} s at "
        f"{1 / rec.dt:.4g} Hz; {model.name} pendulum model; fixed {mass_name} = {args.mass:g} kg, "
        f"{com_name} = {args.com:g} m; estimating {', '.join(free)}"
        + (f" and {', '.join(coulomb)} where the record separates it" if coulomb else "")
        + f"; arm input from {arm.source}"
    )
    if coulomb:
        est = identify_with_coulomb(rec, model, prior, free, coulomb, arm)
    else:
        est = identify(rec, model, prior, free, arm)
    fields = [n for n in est.names if n in Params.names()]
    print(estimate_table(est, prior={n: getattr(prior, n) for n in fields}))
    print("\ncorrelation")
    print(correlation_table(est))
    rms = ", ".join(f"{o} {1e3 * v:.3g} mrad" for o, v in est.rms.items())
    print(f"\nfit RMS: {rms}; condition number {est.condition:.3g}; {est.nfev} evaluations")
    if args.figure:
        save_figure(figure_fit(est), Path(args.figure))
        print(f"wrote the fit figure to {args.figure}")
    for s in est.statements:
        print(f"warning: {s}")
    if not est.identifiable:
        raise RdipError(f"no parameter file written: {est.statements[0]}")
    if est.params is None:
        why = next(s for s in est.statements if s.startswith(INVALID))
        raise RdipError(f"no parameter file written: {why}")
    prov = provenance(
        est,
        data=str(args.data),
        fixed={mass_name: args.mass, com_name: args.com},
        extra={
            "pendulum": k,
            "prior": args.params
            or "built-in (the paper's rig, docs/reference/model.md#parameters)",
        },
    )
    est.params.to_toml(out, provenance=prov)
    print(f"wrote {out} (parameter hash {est.params.content_hash()}; estimates in [provenance])")
    return 0


def cmd_excite(args) -> int:
    """an arm command sequence (1 kHz) for an identification experiment

    Write a CSV t,u of arm accelerations held per 1 ms sample: free decay (arm at rest), or a
    sine / chirp of the arm angle with smooth ramps, checked against the rig's limits.
    """
    from rdip.identify import experiments as ex
    from rdip.identify.reduced import SINGLE
    from rdip.identify.simulate import simulate

    out = check_out_file(args.out, args, (args.params,))
    limits = ex.ArmLimits(args.theta_max, args.theta_dot_max, args.u_max)
    if args.kind == "free-decay":
        exc = ex.free_decay(args.duration)
    elif args.kind == "sine":
        exc = ex.sine(args.amplitude, args.freq, args.duration, args.ramp, args.settle)
    else:
        exc = ex.chirp(args.amplitude, args.f0, args.f1, args.duration, args.ramp, args.settle)
    exc.check(limits)
    ex.write_commands(out, exc, limits)
    use = exc.limit_use(limits)
    print(
        f"wrote {out}: {exc.kind}, {exc.t.size} commands at 1 kHz ({exc.duration:g} s); limit use "
        + ", ".join(f"{k} {v:.0f} %" for k, v in use.items())
    )
    if exc.kind == "free-decay":
        print(
            "hold the arm at rest, deflect pendulum 1 by 0.3-0.5 rad and release at t = 0 (by "
            "about 1.5 rad, for 60 s, to tell Coulomb from viscous friction)"
        )
        return 0
    prior = load_params(args.params)
    x = simulate(SINGLE, [0.0, -math.pi, 0.0, 0.0], exc.t, exc.u[:-1], p=prior.vector())
    swing = float(np.abs(x[:, 1] + math.pi).max())
    print(
        f"predicted pendulum-1 swing (alone, parameters {prior.content_hash()}): "
        f"{swing:.2f} rad from hanging"
    )
    if swing > math.pi / 2:
        print(
            "warning: the pendulum would swing above the horizontal; reduce --amplitude or move "
            "the frequency away from its resonance"
        )
    return 0


def register(subparsers) -> None:
    """Add `identify`, `record` and `excite` to the `rdip` subcommands."""
    from rdip.core.hardware import ENCODER_CPR
    from rdip.core.params import Params
    from rdip.identify.experiments import MAX_DURATION, MAX_FREQUENCY, ArmLimits

    cpr = ",".join(map(str, ENCODER_CPR))
    arm = ArmLimits()
    p = command(subparsers, "identify", cmd_identify)
    p.add_argument("data", metavar="DATA.csv", help="recording: t,theta,alpha[,beta]")
    p.add_argument("--pendulum", type=int, choices=(1, 2), required=True)
    mass, length = Params.ranges()["M1"], Params.ranges()["l1"]
    p.add_argument(
        "--mass",
        type=real(mass.lo, mass.hi, "kg"),
        required=True,
        metavar="KG",
        help="measured mass",
    )
    p.add_argument(
        "--com",
        type=real(length.lo, length.hi, "m"),
        required=True,
        metavar="M",
        help="measured pivot-to-CoM distance",
    )
    p.add_argument(
        "--params",
        metavar="FILE",
        help="parameter file for every value not estimated (default: the paper's rig); for "
        "--pendulum 2 use the file written for pendulum 1",
    )
    p.add_argument(
        "--input",
        metavar="COMMANDS.csv",
        help="the command sequence that drove the arm (rdip excite); default: the arm "
        "acceleration from the recorded theta (Savitzky-Golay)",
    )
    p.add_argument(
        "--cpr",
        nargs="?",
        const=cpr,
        metavar="T,A,B",
        help="the angle columns are encoder counts with these counts per revolution "
        f"(default with no value: {cpr})",
    )
    p.add_argument(
        "--free",
        metavar="NAMES",
        help="comma-separated fields to estimate (default Ixx, c and, where the record tells "
        "them apart, the Coulomb friction fc)",
    )
    p.add_argument("--figure", metavar="PNG", help="write the fit figure")
    p.add_argument("--out", required=True, metavar="FILE", help="parameter TOML file to write")
    p.add_argument("--force", action="store_true", help=FORCE_HELP["file"] + " (--out, --figure)")

    p = command(subparsers, "record", cmd_record)
    p.add_argument("commands", metavar="COMMANDS.csv", help="command file of `rdip excite`")
    p.add_argument("--pendulum", type=int, choices=(1, 2), required=True)
    p.add_argument("--params", metavar="FILE", help="the simulated rig's true parameters")
    p.add_argument(
        "--alpha0",
        type=deflection,
        default=0.3,
        metavar="RAD",
        help="initial deflection of pendulum 1 from hanging (default 0.3)",
    )
    p.add_argument("--beta0", type=deflection, default=0.0, metavar="RAD")
    p.add_argument(
        "--noise",
        type=real(0.0, 1.0, "rad"),
        default=0.0,
        metavar="RAD",
        help="Gaussian encoder noise on top of quantisation",
    )
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--out", required=True, metavar="FILE")
    p.add_argument("--force", action="store_true", help=FORCE_HELP["file"])

    p = command(subparsers, "excite", cmd_excite)
    p.add_argument("kind", choices=("free-decay", "sine", "chirp"))
    seconds = real(0.0, MAX_DURATION, "s", lo_open=True)
    hertz = real(0.0, MAX_FREQUENCY, "Hz", lo_open=True)
    p.add_argument("--duration", type=seconds, default=20.0, metavar="S", help="excitation length")
    p.add_argument(
        "--amplitude",
        type=real(0.0, unit="rad", lo_open=True),
        default=0.05,
        metavar="RAD",
        help="arm amplitude",
    )
    p.add_argument("--freq", type=hertz, default=1.0, metavar="HZ", help="sine frequency")
    p.add_argument("--f0", type=hertz, default=0.3, metavar="HZ", help="chirp start frequency")
    p.add_argument("--f1", type=hertz, default=3.0, metavar="HZ", help="chirp end frequency")
    p.add_argument("--ramp", type=seconds, default=1.0, metavar="S", help="fade in/out time")
    p.add_argument(
        "--settle",
        type=real(0.0, MAX_DURATION, "s"),
        default=5.0,
        metavar="S",
        help="rest after (decay)",
    )
    for flag, default, unit in (
        ("--theta-max", arm.theta_max, "rad"),
        ("--theta-dot-max", arm.theta_dot_max, "rad/s"),
        ("--u-max", arm.u_max, "rad/s^2"),
    ):
        metavar = unit.upper().replace("/", "_").replace("^", "")
        p.add_argument(
            flag, type=real(0.0, unit=unit, lo_open=True), default=default, metavar=metavar
        )
    p.add_argument("--params", metavar="FILE", help="parameters for the predicted swing")
    p.add_argument("--out", required=True, metavar="FILE")
    p.add_argument("--force", action="store_true", help=FORCE_HELP["file"])


def cmd_record(args) -> int:
    """record an experiment on the simulated rig (a virtual rig to practise on)

    Drive the simulated rig (encoders quantised at the rig's counts per revolution,
    rdip.core.hardware) with a command file from `rdip excite`, from rest with pendulum 1
    deflected by --alpha0 from hanging, and write the recording t,theta,alpha[,beta] that
    `rdip identify` reads. --pendulum 1 removes pendulum 2 (the paper's set-up).
    """
    import math

    import numpy as np

    from rdip.identify.experiments import Excitation, read_commands
    from rdip.identify.recording import write_recording
    from rdip.identify.synthetic import synthesise

    out = check_out_file(args.out, args, (args.commands, args.params))
    params = load_params(args.params)
    t, u = read_commands(args.commands)
    exc = Excitation("recorded", t, u, np.zeros_like(t), np.zeros_like(t))
    rec = synthesise(
        params,
        exc,
        -math.pi + args.alpha0,
        args.beta0,
        rng=np.random.default_rng(args.seed),
        noise_std=args.noise,
        single=args.pendulum == 1,
    )
    write_recording(out, rec, comment=f"simulated rig, parameters {params.content_hash()}")
    print(
        f"wrote {out}: {t.size} samples ({t[-1]:.1f} s) of the simulated rig "
        f"(pendulum {'1 alone' if args.pendulum == 1 else '1 and 2'}, parameters "
        f"{params.content_hash()})"
    )
    return 0

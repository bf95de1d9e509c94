"""``auvdepth simulate`` and ``reproduce``: time simulation and the paper's pipeline."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from auvdepth import validation as v
from auvdepth.cli.cascade import structure_args
from auvdepth.cli.common import (
    FIT_METHOD_HELP,
    Number,
    atomic_write,
    check_writable,
    convention_arg,
    design_model_from_args,
    emit,
    figure_format,
    gains_from_args,
    json_arg,
    parse_commands,
    parse_disturbance,
    plant_args,
    plant_from_args,
    refuse,
    refuse_existing,
    rule_args,
    vehicle_arg,
)
from auvdepth.textformat import dumps, fmt, table

#: This module's commands and their one-line help (``auvdepth --help`` lists them).
COMMANDS: dict[str, str] = {
    "simulate": "closed-loop depth simulation (IPDT or full linear model)",
    "reproduce": "reproduce the paper: results.json, Figs. 2-9 (SVG) and report.html",
}


def _full_tf(model: Any) -> Any:
    from auvdepth.models.transfer import depth_transfer_function

    return depth_transfer_function(model)


def _cmd_simulate(args: argparse.Namespace) -> int:
    import math

    from auvdepth.simulation.inputs import LoopSettings
    from auvdepth.simulation.linear import simulate
    from auvdepth.validation import check_samples

    ipdt_plant = args.gain is not None or args.dead_time is not None
    if ipdt_plant:
        refuse(
            args, ("--vehicle", "--convention", "--speed"), "to an IPDT plant (--gain/--dead-time)"
        )
        refuse(
            args,
            ("--plot-states",),
            "to an IPDT plant (--gain/--dead-time): it plots a vehicle's heave velocity, pitch "
            "and pitch rate, which K e^(-ds)/s does not have",
        )
    if args.rule is None:
        refuse(args, ("--gain-margin", "--phase-margin-deg"), "without --rule")
        if args.observer is None or ipdt_plant:
            refuse(
                args,
                ("--fit-method",),
                "here: it fits the vehicle's IPDT model for --rule or --observer",
            )
    else:
        refuse(
            args,
            ("--derivative-filter-time",),
            "to a --rule design (the rules give an ideal derivative); give --kp/--kd instead",
        )
    if args.commands is not None:
        refuse(args, ("--step",), "with --commands, which replaces the step")
    if args.no_saturation:
        refuse(args, ("--saturation-deg",), "with --no-saturation")
    for path in (args.csv, args.plot, args.plot_states):
        if path is not None:
            check_writable(path)
    for path in (args.plot, args.plot_states):
        if path is not None:
            figure_format(path)
    reference: Any = args.step if args.commands is None else parse_commands(args.commands)
    disturbance = None if args.disturbance is None else parse_disturbance(args.disturbance)
    plant, kind = plant_from_args(args)
    plant_name = (
        f"IPDT K = {plant.gain:.4g} m/(s rad), d = {plant.dead_time:.4g} s"
        if kind == "ipdt"
        else f"full linear model of {args.vehicle} ({plant.convention} convention, "
        f"u0 = {plant.speed:g} m/s)"
    )
    plant_delay = plant.dead_time if kind == "ipdt" else 0.0
    if args.dt <= args.t_end:  # (else the simulator says so)
        check_samples("the input delay / dt", plant_delay + args.extra_delay, args.dt)
    gains, notes = _controller(args, kind)
    design_model: dict[str, Any] | None = None
    cascade = hasattr(gains, "inner")  # its --rule is the outer loop's, on its own model
    if (args.rule is not None and not cascade) or args.observer is not None:
        design_model = design_model_from_args(args)[2]
    if args.saturation_deg is not None:
        saturation: float | None = math.radians(args.saturation_deg)
    elif kind == "linear":
        from auvdepth.models.vehicle import load_vehicle

        saturation = load_vehicle(args.vehicle).stern_plane_limit
    else:
        saturation = math.radians(30.0)
    if args.no_saturation:
        saturation = None
    lag: Any = 0.0 if kind == "ipdt" else "vehicle"
    limit_on: Any = "command"
    if kind == "linear":  # the vehicle's servo: its lag and where its limit acts
        from auvdepth.models.vehicle import load_vehicle

        servo = load_vehicle(args.vehicle).servo
        lag, limit_on = servo.time_constant, servo.limit_on
    if args.actuator_time_constant is not None:
        lag = args.actuator_time_constant
    from auvdepth.validation import positive

    if saturation is not None:
        positive("--saturation-deg", saturation, "give a positive travel limit")
    run_kwargs: dict[str, Any] = {}
    run: Any = simulate
    observer_info: dict[str, Any] | None = None
    if args.observer is not None:
        from auvdepth.analysis.frequency import stability_margins
        from auvdepth.design.observer import DisturbanceObserver, observer_stability_margins
        from auvdepth.simulation.observer import simulate_with_observer

        nominal = design_model_from_args(args)[0]
        obs = DisturbanceObserver.from_ipdt(nominal, args.observer)
        run = simulate_with_observer
        run_kwargs["observer"] = obs
        with_obs = observer_stability_margins(plant, gains, obs)
        without = stability_margins(nominal if kind == "ipdt" else _full_tf(plant), gains)
        observer_info = {
            "observer": obs.to_dict(),
            "equivalent_integral_gain": obs.equivalent_integral_gain(gains)
            if gains.ki == 0.0
            else None,
            "margins_with_observer": with_obs.to_dict(),
            "margins_without_observer": without.to_dict(),
        }
        notes.append(
            f"disturbance observer Q = 1/({args.observer:g} s + 1) on K = {nominal.gain:.4g}, "
            f"d = {nominal.dead_time:.4g} s: GM {fmt(without.gain_margin, 4)} -> "
            f"{fmt(with_obs.gain_margin, 4)}, PM {fmt(without.phase_margin_deg, 4)} -> "
            f"{fmt(with_obs.phase_margin_deg, 4)} deg, delay margin "
            f"{fmt(without.delay_margin, 4)} -> {fmt(with_obs.delay_margin, 4)} s"
        )
    settings = LoopSettings(
        t_end=args.t_end,
        dt=args.dt,
        reference=reference,
        saturation=saturation,
        rate_limit=None if args.rate_limit_deg_s is None else math.radians(args.rate_limit_deg_s),
        actuator_time_constant=lag,
        limit_on=limit_on,
        derivative_on=args.derivative_on,
        extra_delay=args.extra_delay,
        disturbance=disturbance,
        prefilter_time=args.prefilter_time,
    )
    result = run(plant, gains, settings=settings, **run_kwargs)
    if args.csv is not None:
        atomic_write(args.csv, result.write_csv)
    if args.plot is not None:
        from auvdepth.report.figures import figure_states, figure_step

        fig = figure_step({"depth": result}, "auvdepth simulate")
        atomic_write(args.plot, lambda p: fig.savefig(p, dpi=130, format=figure_format(args.plot)))
    if args.plot_states is not None:
        from auvdepth.report.figures import figure_states

        sfig = figure_states({"vehicle": result}, "auvdepth simulate: vehicle states")
        atomic_write(
            args.plot_states,
            lambda p: sfig.savefig(p, dpi=130, format=figure_format(args.plot_states)),
        )
    data = result.to_dict()
    data["notes"] = notes
    data["settings"] = {"plant": plant_name, "design_model": design_model}
    if observer_info is not None:
        data.update(observer_info)
    m = result.metrics
    if disturbance is not None:
        data["load_response"] = _load_response(
            result, disturbance, gains, args.observer is not None
        )
    if args.json:
        emit(dumps(data))
        return 0
    stepped = m.rise_time is not None or m.overshoot_percent is not None
    before = (
        "" if disturbance is None else f" (before the load at {fmt(disturbance.start_time)} s)"
    )
    rows: list[list[Any]] = []
    if stepped:
        rows += [
            [f"rise time (10-90 %) [s]{before}", m.rise_time],
            [
                f"settling time (2 %) [s]{before}",
                NOT_SETTLED if m.settling_time is None else m.settling_time,
            ],
            [f"overshoot [%]{before}", m.overshoot_percent],
        ]
    rows += [
        ["peak stern plane [deg]", m.peak_stern_plane_deg],
        ["IAE [m s]", m.iae],
        ["ISE [m^2 s]", m.ise],
        ["error at the end (command - depth) [m]", m.steady_state_error],
        ["time at the travel limit [s]", m.time_in_saturation],
    ]
    if disturbance is not None:
        load = data["load_response"]
        rows += [
            ["peak error after the load [m]", load["peak_error"]],
            [
                "recovery time after the load [s]",
                load["recovery_time"] if load["recovered"] else NOT_RECOVERED,
            ],
        ]
    rows += [["diverged", result.diverged], ["linear loop stable", result.loop_stable]]
    emit(f"plant: {plant_name}")
    if design_model is not None:
        emit(f"design model: {design_model['name']}")
    loops = [("", gains)] if not hasattr(gains, "inner") else [
        ("outer ", gains.outer), ("inner ", gains.inner)
    ]  # fmt: skip
    emit(
        "; ".join(
            f"{name}kp = {fmt(g.kp)}, ki = {fmt(g.ki)}, kd = {fmt(g.kd)}" for name, g in loops
        )
        + f"; dt = {fmt(args.dt)} s, t_end = {fmt(args.t_end)} s"
    )
    emit(table(["metric", "value"], rows, digits=4))
    if disturbance is not None:
        emit(f"note: {data['load_response']['note']}")
    for n in [*notes, *result.messages]:
        emit(f"note: {n}")
    return 0


def _controller(args: argparse.Namespace, kind: str) -> tuple[Any, list[str]]:
    """The gains of ``simulate``: the single loop's (--kp.., --rule), or a cascade's design
    (--structure cascade, or auto on a vehicle no depth-only PD holds, without --kp)."""
    from auvdepth.cli.cascade import INNER_FLAGS, design_from_args, wants_cascade

    vehicle = None
    if kind != "ipdt" and not (args.structure == "auto" and args.kp is not None):
        from auvdepth.models.vehicle import load_vehicle

        vehicle = load_vehicle(args.vehicle)
    cascade, why = wants_cascade(args, vehicle)
    if not cascade:
        refuse(args, INNER_FLAGS, "to the single loop; give --structure cascade")
        return gains_from_args(args)
    if vehicle is None:
        from auvdepth.errors import InputError

        raise InputError(
            "--structure cascade needs a vehicle (its inner loop feeds back pitch), not "
            "--gain/--dead-time"
        )
    refuse(
        args,
        ("--kp", "--ki", "--kd", "--derivative-filter-time", "--observer", "--fit-method"),
        "to a cascade, whose gains come from its design (see 'auvdepth tune --structure cascade')",
    )
    design = design_from_args(args, vehicle, args.extra_delay)
    notes = ([why] if why else []) + [f"cascade design: {n}" for n in design.notes]
    m = design.margins.stern_plane
    notes.append(
        f"cascade margins at the stern plane: GM {fmt(m.gain_margin, 4)}, PM "
        f"{fmt(m.phase_margin_deg, 4)} deg, delay margin {fmt(m.delay_margin, 4)} s, Ms "
        f"{fmt(m.max_sensitivity, 4)}"
    )
    return design.gains, notes


#: How a table shows a run that does not settle, and a load that is not rejected.
NOT_SETTLED = "not settled"
NOT_RECOVERED = "not recovered"


def _load_response(result: Any, disturbance: Any, gains: Any, observer: bool) -> dict[str, Any]:
    """Offset, peak error and recovery of a run under a load, with a note saying what they
    mean (the JSON of simulate's ``load_response``)."""
    import math

    import numpy as np

    m = result.metrics
    k0 = int(np.searchsorted(result.time, disturbance.start_time - 1e-9))
    error = result.reference - result.depth
    peak = float(np.max(np.abs(error[k0:]))) if k0 < error.size else None
    recovered = m.recovery_time is not None
    offset = m.steady_state_error
    if recovered:
        note = (
            f"the load from {disturbance.start_time:g} s is rejected: the depth is back at the "
            f"command {m.recovery_time:.4g} s after its onset (within 2 % of the peak error)"
        )
    else:
        note = (
            f"the depth is not back at the command after the load from "
            f"{disturbance.start_time:g} s: the error is {offset:.4g} m at {result.time[-1]:g} s"
        )
        pd_offset = (
            not hasattr(gains, "inner")  # a single loop
            and gains.ki == 0.0
            and not observer
            and disturbance.kind != "ramp"
            and gains.kp != 0.0
            and math.isfinite(disturbance.magnitude)
        )
        if pd_offset:
            note += (
                f"; PD on an integrating plant keeps the offset -d_u/Kp = "
                f"{-disturbance.magnitude / gains.kp:.4g} m for good (add --observer LAMBDA or "
                "integral action to remove it)"
            )
    return {
        "onset": disturbance.start_time,
        "offset": offset,
        "peak_error": peak,
        "recovered": recovered,
        "recovery_time": m.recovery_time,
        "note": note,
    }


# -------------------------------------------------------------------------- reproduce
def _cmd_reproduce(args: argparse.Namespace) -> int:
    import math
    import time

    from auvdepth.report.paper import write_reproduction
    from auvdepth.studies.paper import add_cascade, add_nonlinear_verification, run_paper_study
    from auvdepth.validation import positive

    positive("--dt", args.dt)
    positive("--t-end", args.t_end)
    if not args.force:
        refuse_existing(args.out)  # before the work, not after it
    start = time.perf_counter()

    def say(msg: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"[{time.perf_counter() - start:5.1f} s] {msg}\n")
            sys.stderr.flush()

    study = run_paper_study(
        args.vehicle,
        args.convention,
        fit_method=args.fit_method,
        recommended_gain_margin=args.gain_margin,
        observer_time_constant=args.observer,
        recommended_phase_margin=None
        if args.phase_margin_deg is None
        else math.radians(args.phase_margin_deg),
        dt=args.dt,
        t_end=args.t_end,
        verify_nonlinear=False,  # done while the figures are drawn, which do not need it
        cascade=False,  # the same
        progress=say,
    )
    out = write_reproduction(
        study,
        args.out,
        force=args.force,
        progress=say,
        while_drawing=lambda s: add_cascade(add_nonlinear_verification(s, say), say),
    )
    say(f"done: {out / 'report.html'}")
    if args.json:
        emit(
            dumps(
                {
                    "out": str(out),
                    "table_II": study.table_ii_rows(),
                    "recommended_design": study.recommended.to_dict(),
                }
            )
        )
    else:
        rows = study.table_ii_rows()
        emit(
            table(
                [
                    "Am",
                    "Kp printed",
                    "Kp",
                    "Kd printed",
                    "Kd",
                    "GM paper IPDT",
                    "GM fitted IPDT",
                    "GM linear model",
                ],
                [
                    [
                        r["gain_margin_requested"],
                        r["kp_printed"],
                        r["kp"],
                        r["kd_printed"],
                        r["kd"],
                        r["gain_margin_paper_ipdt"],
                        r["gain_margin_fitted_ipdt"],
                        r["gain_margin_linear_model"],
                    ]
                    for r in rows
                ],
                digits=5,
            )
        )
        emit(f"wrote {out}/results.json, {out}/figures/, {out}/report.html")
    return 0


def register(sub: Any) -> None:
    """Add this module's subcommands to the ``auvdepth`` parser."""
    p = sub.add_parser(
        "simulate",
        help=COMMANDS["simulate"],
        description="Sampled-data closed-loop simulation of the depth loop: exact zero-order "
        "hold, exact (also fractional) input delay, stern-plane saturation, rate limit and "
        "lag, derivative on the measurement by default.",
    )
    plant_args(p)
    p.add_argument(
        "--extra-delay",
        type=Number(v.DELAY, "extra_delay"),
        default=0.0,
        metavar="SECONDS",
        help="input delay added to the plant's own [s] (default 0)",
    )
    p.add_argument(
        "--kp",
        type=Number(v.GIVEN_CONTROLLER_GAIN, "kp"),
        default=None,
        help="proportional gain [rad/m]",
    )
    p.add_argument(
        "--ki",
        type=Number(v.GIVEN_CONTROLLER_GAIN, "ki"),
        default=None,
        help="integral gain [rad/(m s)]",
    )
    p.add_argument(
        "--kd",
        type=Number(v.GIVEN_CONTROLLER_GAIN, "kd"),
        default=None,
        help="derivative gain [rad s/m]",
    )
    p.add_argument(
        "--derivative-filter-time",
        type=Number(v.TIME_CONSTANT.allowing_zero(), "derivative_filter_time"),
        default=0.0,
        metavar="TF",
        help="derivative filter time constant [s] (default 0: none)",
    )
    rule_args(p)
    p.add_argument(
        "--step",
        type=Number(v.DEPTH, "step"),
        default=1.0,
        metavar="METRES",
        help="depth step at t = 0 [m] (default 1)",
    )
    p.add_argument(
        "--commands",
        default=None,
        metavar="T:Z,...|FILE.csv",
        help="depth-command sequence: TIME:DEPTH pairs [s:m] separated by commas, "
        "or a CSV file of time,depth rows (replaces --step)",
    )
    p.add_argument(
        "--disturbance",
        default=None,
        metavar="SPEC",
        help="input-referred load in degrees of stern plane: constant:DEG, "
        "step:DEG@SECONDS or ramp:DEG_PER_S/s@SECONDS (positive pushes deeper)",
    )
    p.add_argument(
        "--saturation-deg",
        type=Number(v.STERN_PLANE_LIMIT.in_degrees(), "saturation"),
        default=None,
        metavar="DEG",
        help="stern-plane travel limit [deg] (default: the vehicle's, 30 for IPDT)",
    )
    p.add_argument("--no-saturation", action="store_true", help="no travel limit")
    p.add_argument(
        "--rate-limit-deg-s",
        type=Number(v.RATE_LIMIT.in_degrees(), "rate_limit"),
        default=None,
        metavar="DEG_PER_S",
        help="stern-plane rate limit [deg/s] (default: none)",
    )
    p.add_argument(
        "--actuator-time-constant",
        type=Number(v.TIME_CONSTANT.allowing_zero(), "actuator_time_constant"),
        default=None,
        metavar="SECONDS",
        help="first-order actuator lag [s] (default: the vehicle's servo, which also says "
        "where its travel limit acts; 0 for an IPDT plant)",
    )
    p.add_argument(
        "--derivative-on",
        choices=["measurement", "error"],
        default="measurement",
        help="differentiate the measured depth (default, no kick) or the error",
    )
    p.add_argument(
        "--observer",
        type=Number(v.TIME_CONSTANT, "observer time constant lambda"),
        default=None,
        metavar="LAMBDA",
        help="add a disturbance observer d_hat = Q(s)[(s/K) y - e^(-ds) u], Q = 1/(LAMBDA s + 1) "
        "[s], on the IPDT model (--gain/--dead-time, or the vehicle's --fit-method fit); it "
        "removes the PD offset under a constant load (try LAMBDA = 2 d)",
    )
    p.add_argument(
        "--prefilter-time",
        type=Number(v.TIME_CONSTANT, "prefilter_time"),
        default=None,
        metavar="SECONDS",
        help="first-order reference pre-filter time constant [s]",
    )
    p.add_argument(
        "--t-end",
        type=Number(v.TIME_SPAN, "t_end"),
        default=30.0,
        metavar="SECONDS",
        help="duration [s] (default 30)",
    )
    p.add_argument(
        "--dt",
        type=Number(v.SAMPLE_TIME, "dt"),
        default=0.01,
        metavar="SECONDS",
        help="sample time [s] (default 0.01)",
    )
    p.add_argument(
        "--csv",
        default=None,
        metavar="FILE",
        help="write the time series: time,reference,depth,stern_plane_deg "
        "(+ heave_velocity,pitch_deg,pitch_rate_deg_s for a vehicle)",
    )
    p.add_argument(
        "--plot",
        default=None,
        metavar="FILE",
        help="write a depth and stern-plane plot (.png, .svg or .pdf)",
    )
    p.add_argument(
        "--plot-states",
        default=None,
        metavar="FILE",
        help="write a plot of heave velocity, pitch and pitch rate (.png, .svg or .pdf; "
        "a vehicle only, with or without --plot)",
    )
    json_arg(p)
    structure_args(p)
    p.set_defaults(handler=_cmd_simulate)

    p = sub.add_parser(
        "reproduce",
        help=COMMANDS["reproduce"],
        description="Run Kadam & Tiwari's whole pipeline on the paper's vehicle (or another) "
        "and write DIR/results.json (printed vs computed), DIR/figures/ (SVG of "
        "Figs. 2-9, each on the IPDT and the full model) and a self-contained DIR/report.html. "
        "The designs are checked on the paper's printed IPDT, the vehicle's nominal IPDT (the "
        "exact ramp-asymptote fit every command designs on) and the full linear model. "
        "Writes atomically: a failure leaves no partial output.",
    )
    vehicle_arg(p)
    convention_arg(p)
    p.add_argument(
        "--out",
        default="auvdepth-reproduce",
        metavar="DIR",
        help="output folder (default: auvdepth-reproduce); must not exist",
    )
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    from auvdepth.models.ipdt import IDENTIFICATION_METHODS as _METHODS

    p.add_argument(
        "--fit-method",
        default="ramp-asymptote",
        choices=list(_METHODS),
        help=FIT_METHOD_HELP,
    )
    p.add_argument(
        "--gain-margin",
        type=Number(v.EXACT_GAIN_MARGIN, "gain margin Am"),
        default=2.0,
        metavar="AM",
        help="gain margin of the recommended design (default 2)",
    )
    p.add_argument(
        "--phase-margin-deg",
        type=Number(v.PHASE_MARGIN.in_degrees(), "phase margin"),
        default=None,
        metavar="PM",
        help="phase margin of the recommended design [deg]; default none: the largest Kp "
        "that meets the gain margin (the smallest offset under a constant load, "
        "tan(theta) = 1/(pi/2 + theta)), the design 'auvdepth tune --rule gain-margin' gives",
    )
    p.add_argument(
        "--dt",
        type=Number(v.SAMPLE_TIME, "dt"),
        default=0.01,
        metavar="SECONDS",
        help="simulation sample time [s] (default 0.01)",
    )
    p.add_argument(
        "--t-end",
        type=Number(v.TIME_SPAN, "t_end"),
        default=60.0,
        metavar="SECONDS",
        help="duration of the step simulations [s] (default 60: every Table II design settles)",
    )
    p.add_argument(
        "--observer",
        type=Number(v.TIME_CONSTANT, "observer time constant lambda"),
        default=None,
        metavar="LAMBDA",
        help="disturbance-observer filter time constant [s] of the load-rejection comparison "
        "(default 2 d of the nominal IPDT model, 1.53 s for kadam-tiwari)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    json_arg(p)
    p.set_defaults(handler=_cmd_reproduce)

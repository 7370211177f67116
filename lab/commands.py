"""The lab's subcommands, `holostep experiment ...` and `holostep inspect`: offline work on the
vehicle and on recordings, registered with the CLI as `holostep.commands` (pyproject.toml)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from services.vehicle import VehicleFileError, load_vehicle
from stack import live
from stack.commands import EXIT_USAGE, live_address, serve_arguments
from stack.compose import ComposeError, load


def _bad_input(problems: list[str], compose: str | None = None, vehicle: str | None = None) -> bool:
    """Print every mistake in one go, the flags' and the files', and say whether there was any."""

    try:
        if compose is not None:
            load(compose)
    except ComposeError as exc:
        problems.append(str(exc))
    try:
        if vehicle is not None:
            load_vehicle(vehicle)
    except VehicleFileError as exc:
        problems.append(str(exc))
    for problem in problems:
        print(f"holostep: {problem}", file=sys.stderr)
    return bool(problems)


def cmd_experiment_drawbar(args: argparse.Namespace) -> int:
    from services.sim.quiet import banner_to_stderr

    if _bad_input([], vehicle=args.vehicle):
        return EXIT_USAGE
    vehicle = load_vehicle(args.vehicle)

    with banner_to_stderr():
        from lab.drawbar import experiment
    result = experiment(vehicle, Path(args.plot) if args.plot else None)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    for name, label in (("curve", "floor"), ("face_curve", "face")):
        print(f"{label}: slip  model  measured")
        for p in result[name]:
            print(f"  {p['slip']:5.2f}  {p['mu_model']:.3f}  {p['mu_measured']:.3f}")
        checks = result[f"{label}_checks"]
        print(
            f"  largest error {100 * checks['max_rel_error']:.1f} %, mu(2 %) / peak {checks['mu_2pct_over_peak']:.2f}"
        )
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


def cmd_experiment_faceload(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from services.sim.quiet import banner_to_stderr

    if _bad_input([], vehicle=args.vehicle):
        return EXIT_USAGE
    vehicle = load_vehicle(args.vehicle)
    with banner_to_stderr():
        from lab.faceload import HEIGHTS_MM, faceload, plot
    with tqdm(total=2 * len(HEIGHTS_MM), desc="faceload", unit="climb") as bar:  # on stderr: --json stays clean
        result = faceload(vehicle, progress=bar.update)
    if args.plot:
        plot(result, Path(args.plot))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{result['vehicle']}: motor limit {result['torque_limit_nm']:.3f} N m, peak mu {result['peak_mu']:.3f}")
    print("height   grip      lift (N m)  on top (N m)  front slip at lift  highest rise")

    def nm(v: float | None) -> str:
        return "never" if v is None else f"{v:.2f}"

    for p in result["points"]:
        slip = "" if p["front_slip_at_lift"] is None else f"{100 * p['front_slip_at_lift']:.0f} %"
        row = f"{p['height_mm']:>4} mm  {p['grip']:<8} {nm(p['lift_nm']):>10}  {nm(p['top_nm']):>12}  {slip:>18}"
        print(f"{row}  {p['max_rise_mm']:>9.0f} mm")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


def cmd_experiment_calibrate(args: argparse.Namespace) -> int:
    problems = [] if args.ratio > 0 else ["--ratio: a positive tau_max / (mu N r)"]
    if _bad_input(problems, args.compose, args.base):
        return EXIT_USAGE
    from lab.calibrate import calibrate

    out = Path(args.out or f"runs/calibrate-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    result = calibrate(
        Path(args.compose).resolve(), Path(args.base), args.ratio, Path(args.write), out, args.jobs, args.cluster
    )
    (out / "calibration.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0 if result["calibrated"] else 1


def cmd_experiment_report(args: argparse.Namespace) -> int:
    out = Path(args.dir)
    missing = [f"{out / name}: no such file" for name in ("results.json", "figures.json") if not (out / name).is_file()]
    if missing:
        print("\n".join(f"holostep: {m}" for m in missing), file=sys.stderr)
        return EXIT_USAGE
    from lab.report import redraw

    print(redraw(out))
    return 0


def cmd_experiment_paper(args: argparse.Namespace) -> int:
    from lab.methods import METHODS, QUICK

    methods = args.methods.split(",") if args.methods else list(QUICK if args.quick else METHODS)
    problems = [f"--methods: unknown {m!r}; allowed: {', '.join(METHODS)}" for m in methods if m not in METHODS]
    if args.seeds < 2:
        problems.append("--seeds: at least 2 seeded starts per height")
    if _bad_input(problems, args.compose, args.vehicle):  # before any trial starts
        return EXIT_USAGE
    from lab.paper import command_line, experiment

    out = Path(args.out or f"runs/experiment-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    result = experiment(
        Path(args.compose).resolve(),
        out,
        methods,
        seeds=args.seeds,
        quick=args.quick,
        vehicle_file=Path(args.vehicle).resolve() if args.vehicle else None,
        direction=args.direction,
        jobs=args.jobs,
        cluster=args.cluster,
        command=command_line(sys.argv[1:]),
    )
    if args.json:
        light = {m: {k: v for k, v in r.items() if k != "curve"} for m, r in result["methods"].items()}
        print(json.dumps({**result, "methods": light}, indent=2))
    else:
        from lab.report import table_md

        print(table_md(result))
        print(f"report: {out / 'report.md'}")
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    from lab import inspect

    path = Path(args.file)
    try:
        rec = inspect.read(path)
    except inspect.RecordingError as exc:
        print(f"holostep: {exc}", file=sys.stderr)
        return EXIT_USAGE
    result = inspect.summarise(rec)
    print(json.dumps(result, indent=2, sort_keys=True) if args.json else inspect.table(result))
    if args.plot:
        for png in inspect.plot(rec, result, Path(args.plot)):
            print(f"wrote {png}", file=sys.stderr)
    if args.view:
        viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
        subprocess.Popen([viewer, str(path)], start_new_session=True)
    if args.serve is not None or args.web is not None:  # --view here opens the file itself
        return live.serve_file(path, live_address(args), args.web)
    return 0


def register_experiment(sub: argparse._SubParsersAction) -> None:
    exp_p = sub.add_parser("experiment", help="the paper's experiments")
    esub = exp_p.add_subparsers(dest="experiment", required=True, metavar="NAME")
    paper = esub.add_parser(
        "paper", help="P(climb | h) and h50 per method with intervals, the 125 mm slip figures, and a report"
    )
    paper.add_argument("--seeds", type=int, default=20, help="fresh seeded starts per height (default 20)")
    paper.add_argument("--quick", action="store_true", help="a smoke run: two methods, three heights, three seeds")
    paper.add_argument("--out", help="report directory (default runs/experiment-<time>); a rerun resumes from it")
    paper.add_argument("--json", action="store_true", help="print the results as one JSON object")
    paper.add_argument("--direction", choices=["forward", "backward"], default="forward")
    paper.add_argument("--methods", help="comma-separated methods (default: all; lab/methods.py)")
    paper.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="local cluster workers (default: cores)")
    paper.add_argument("--cluster", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://10.0.0.5:8786, instead")
    paper.add_argument("--compose", default="compose/paper.yaml", help="the base process set")
    paper.add_argument("--vehicle", help="another vehicle file in the base set's place (e.g. one of the regime family)")
    paper.set_defaults(func=cmd_experiment_paper)
    cal = esub.add_parser(
        "calibrate", help="a vehicle of a given regime whose standard controller has h50 = 125 mm (calibration seeds)"
    )
    cal.add_argument("--base", default="compose/vehicles/paper-calibrated.yaml", help="the vehicle to start from")
    cal.add_argument(
        "--ratio", type=float, required=True, help="tau_max / (mu N r) at the face, kept while calibrating"
    )
    cal.add_argument("--write", required=True, help="the vehicle file to write")
    cal.add_argument("--compose", default="compose/paper.yaml", help="the base process set")
    cal.add_argument("--out", help="trial cache directory (default runs/calibrate-<time>)")
    cal.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="local cluster workers (default: cores)")
    cal.add_argument("--cluster", metavar="ADDRESS", help="a Dask scheduler instead of the local cluster")
    cal.set_defaults(func=cmd_experiment_calibrate)
    rep = esub.add_parser("report", help="redraw a finished experiment's report and figures, running no trial")
    rep.add_argument("dir", help="the experiment's --out directory (results.json, figures.json)")
    rep.set_defaults(func=cmd_experiment_report)
    drawbar = esub.add_parser("drawbar", help="the contact model checked in pybullet: traction against imposed slip")
    drawbar.add_argument("--vehicle", default="compose/vehicles/default.yaml", help="vehicle file (wheel, friction)")
    drawbar.add_argument("--json", action="store_true", help="one JSON object: curve, face_curve and the checks")
    drawbar.add_argument("--plot", metavar="PNG", help="write the curves, model beside measurement")
    drawbar.set_defaults(func=cmd_experiment_drawbar)
    face = esub.add_parser("faceload", help="the wheel torque that lifts the leading pair up a step face, per height")
    face.add_argument("--vehicle", default="compose/vehicles/paper-friction-limited.yaml", help="vehicle file")
    face.add_argument("--json", action="store_true", help="one JSON object: lift and climb torque per height and grip")
    face.add_argument("--plot", metavar="PNG", help="write torque against height, with the motor's limit")
    face.set_defaults(func=cmd_experiment_faceload)


def register_inspect(sub: argparse._SubParsersAction) -> None:
    insp = sub.add_parser("inspect", help="summarise a recording (.rrd): slip, c, gaps, faults, hash")
    insp.add_argument("file", help="a run's recording.rrd")
    insp.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    insp.add_argument("--plot", metavar="DIR", help="write PNG figures like the paper's Fig. 3 and 4")
    insp.add_argument("--view", action="store_true", help="open the recording in the Rerun viewer")
    serve_arguments(insp, "serve the recording from a gRPC server until Ctrl-C")
    insp.set_defaults(func=cmd_inspect)

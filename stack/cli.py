"""`holostep`: one command line for launching, in-process runs, schemas and the e-stop.

User mistakes (bad files, bad --set, missing paths) end as one line on stderr and
exit code 2; only bugs show a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from stack import live, privileges, security
from stack.compose import ComposeError, load
from stack.security import SecurityError

EXIT_USAGE = 2


def _run_dir(arg: str | None, name: str) -> Path:
    if arg:
        return Path(arg).resolve()
    return (Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}").resolve()


def cmd_up(args: argparse.Namespace) -> int:
    from stack import hosts
    from stack.launcher import Launcher

    sets = [*(args.set or []), *(["router.secure=true"] if getattr(args, "secure", False) else [])]
    compose = load(args.file, sets)
    serve = _live(args)
    if serve is not None:  # the watchers' settings, checked as any other --set
        compose = load(args.file, [*sets, *live.sets(compose, serve, args.web)])
        _watch(args, serve)
    host = getattr(args, "host", None)
    certs = Path(args.certs).resolve() if getattr(args, "certs", None) else None
    hosts.check(compose, host, certs)
    passwords = None
    if getattr(args, "credentials_fd", None) is not None:
        if not compose.router.secure:
            raise SecurityError("--credentials-fd needs --secure")
        local = [n for s, _, n in compose.node_ids() if host is None or compose.services[s].host == host]
        passwords = security.read_passwords(args.credentials_fd, local)
    run_dir = _run_dir(args.run_dir, compose.name)
    privileges.check(compose, host, run_dir)
    return Launcher(compose, run_dir, host=host, certs=certs, passwords=passwords).run()


def _live(args: argparse.Namespace) -> str | None:
    """Where the run is served live (IP:PORT), if --serve, --web or --view asks (`holostep run` has none)."""
    asked, web, view = getattr(args, "serve", None), getattr(args, "web", None), getattr(args, "view", False)
    if asked is None and web is None and not view:
        return None
    if web == 0:
        args.web = live.free_port()
    return live.address(asked or None)


def _watch(args: argparse.Namespace, serve: str) -> None:
    """Say where to watch, and open the viewer for --view."""
    print(f"holostep: live: rerun --connect {live.url(serve)}", flush=True)
    if args.web is not None:
        print(f"holostep: live in a browser: http://127.0.0.1:{args.web}/?url={live.url(serve)}", flush=True)
    if args.view and live.spawn_viewer(serve) is None:
        print("holostep: --view: no rerun viewer installed; connect one with the line above", file=sys.stderr)


def cmd_graph(args: argparse.Namespace) -> int:
    from stack import graph_view
    from stack.compose import process_graph

    g = process_graph(load(args.file, args.set or []))
    if args.png:
        graph_view.draw(g, Path(args.png), title=Path(args.file).name)
    if args.json:
        print(json.dumps(g.as_json(), indent=2))
    else:
        print(graph_view.text(g))
    return 0


def cmd_certs(args: argparse.Namespace) -> int:
    from stack import certs

    try:
        written = certs.make(Path(args.dir), certs.parse_hosts(args.hosts))
    except certs.CertsError as exc:
        print(f"holostep: certs: {exc}", file=sys.stderr)
        return EXIT_USAGE
    for path in written:
        print(path)
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    if not args.inprocess:
        return cmd_up(args)
    from stack import inprocess

    compose = load(args.file, args.set or [])
    run_dir = _run_dir(args.run_dir, compose.name)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "compose.json").write_text(compose.model_dump_json(indent=2))
    started = time.monotonic()

    def progress(tick: int) -> None:
        if tick % 1000 == 0:
            print(f"\rholostep: tick {tick}  ({time.monotonic() - started:.1f} s)", end="", file=sys.stderr, flush=True)

    try:
        result = inprocess.run(compose, run_dir, progress)
    except inprocess.InprocessError as exc:
        print(f"\nholostep: {exc}", file=sys.stderr)
        return 1
    print(file=sys.stderr)
    finished = result.finished
    print(
        f"holostep: in-process run {'ok' if result.ok else 'failed'} after {result.ticks} ticks"
        + (f": {finished.text}" if finished else "")
    )
    for event in result.events:
        if event.level in ("error", "critical"):
            print(f"{event.source:>12} ! {event.level} {event.kind} {event.text}")
    summary = run_dir / "summary.txt"
    if summary.is_file():
        print(summary.read_text().rstrip())
    return 0 if result.ok else 1


def cmd_schemas_export(args: argparse.Namespace) -> int:
    from schemas.export import export

    for path in export(Path(args.dir)):
        print(path)
    return 0


def _bad_input(problems: list[str], compose: str | None = None, vehicle: str | None = None) -> bool:
    """Print every mistake in one go, the flags' and the files', and say whether there was any."""
    from services.vehicle import VehicleFileError, load_vehicle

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
    import json

    from services.sim.quiet import banner_to_stderr
    from services.vehicle import load_vehicle

    if _bad_input([], vehicle=args.vehicle):
        return EXIT_USAGE
    vehicle = load_vehicle(args.vehicle)

    with banner_to_stderr():
        from services.experiment.drawbar import experiment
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
    import json

    from tqdm import tqdm

    from services.sim.quiet import banner_to_stderr
    from services.vehicle import load_vehicle

    if _bad_input([], vehicle=args.vehicle):
        return EXIT_USAGE
    vehicle = load_vehicle(args.vehicle)
    with banner_to_stderr():
        from services.experiment.faceload import HEIGHTS_MM, faceload, plot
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
    import json

    problems = [] if args.ratio > 0 else ["--ratio: a positive tau_max / (mu N r)"]
    if _bad_input(problems, args.compose, args.base):
        return EXIT_USAGE
    from services.experiment.calibrate import calibrate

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
    from services.experiment.report import redraw

    print(redraw(out))
    return 0


def cmd_experiment_paper(args: argparse.Namespace) -> int:
    import json

    from services.experiment.methods import METHODS, QUICK

    methods = args.methods.split(",") if args.methods else list(QUICK if args.quick else METHODS)
    problems = [f"--methods: unknown {m!r}; allowed: {', '.join(METHODS)}" for m in methods if m not in METHODS]
    if args.seeds < 2:
        problems.append("--seeds: at least 2 seeded starts per height")
    if _bad_input(problems, args.compose, args.vehicle):  # before any trial starts
        return EXIT_USAGE
    from services.experiment.paper import command_line, experiment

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
        from services.experiment.report import table_md

        print(table_md(result))
        print(f"report: {out / 'report.md'}")
    return 0


def _send(args: argparse.Namespace, key: str, msg: object, what: str) -> int:
    """One operator message: to `--connect` endpoints or the router of `--run-dir`, logged in as
    the operator when that run is `--secure`."""
    import json

    import zenoh

    from schemas.codec import encode
    from stack import keys, security
    from stack.session import config

    endpoints, login = list(args.connect or []), None
    if args.run_dir:  # the run's router, and under --secure its operator login
        run = Path(args.run_dir)
        try:
            endpoints += json.loads((run / "router.json").read_text())["endpoints"]
        except (OSError, ValueError, KeyError) as exc:
            print(f"holostep: {what} --run-dir {run}: no router.json ({exc})", file=sys.stderr)
            return EXIT_USAGE
        login = security.operator_login(run)
    if not endpoints:
        print(f"holostep: {what}: give --connect ENDPOINT or --run-dir DIR", file=sys.stderr)
        return EXIT_USAGE
    try:
        session = zenoh.open(config("client", connect=endpoints, extra=login))
    except zenoh.ZError as exc:
        print(f"holostep: {what}: no session on {', '.join(endpoints)}: {str(exc).split('!')[0]}", file=sys.stderr)
        return 1
    try:
        payload, encoding = encode(msg)
        # BLOCK: an operator's e-stop or resume waits for room in the queue, never dropped
        session.put(
            keys.absolute(args.robot, key),
            payload,
            encoding=encoding,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        time.sleep(0.2)  # let the put leave before the session closes
    finally:
        session.close()
    return 0


def cmd_estop(args: argparse.Namespace) -> int:
    from schemas.messages import EStop

    rc = _send(args, "estop", EStop(source="cli", reason=args.reason), "estop")
    if rc == 0:
        print(f"holostep: e-stop sent to holostep/{args.robot}")
    return rc


def cmd_resume(args: argparse.Namespace) -> int:
    """After a recoverable safe stop (a restarted drive): the operator's go-ahead. The supervisor
    refuses it, with an event, while a lost node is still missing or after an e-stop."""
    from schemas.messages import Resume

    rc = _send(args, "resume", Resume(source="cli", reason=args.reason), "resume")
    if rc == 0:
        print(f"holostep: resume sent to holostep/{args.robot} (the supervisor's events say whether it took)")
    return rc


def cmd_inspect(args: argparse.Namespace) -> int:
    import json
    import shutil
    import subprocess

    from services.recorder import inspect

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
        return live.serve_file(path, _live(args), args.web)
    return 0


def _serve_arguments(p: argparse.ArgumentParser, what: str) -> None:
    """--serve and --web, alike for a run (`up`) and a recording (`inspect`)."""
    p.add_argument(
        "--serve",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help=f"{what} (IP:PORT or PORT; default loopback, a free port); prints the `rerun --connect` line",
    )
    p.add_argument(
        "--web", nargs="?", const=0, type=int, metavar="PORT", help="--serve, and Rerun's web viewer on this port"
    )


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="holostep", description="Distributed stack for a 7-wheel step-climbing vehicle.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def launch_args(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("file", help="compose file, e.g. compose/step125.yaml")
        sp.add_argument(
            "--set",
            action="append",
            metavar="KEY=VALUE",
            help="override a field, value parsed as YAML (e.g. estimator.method=standard); repeatable",
        )
        sp.add_argument("--run-dir", help="where logs, pids and results go (default runs/<name>-<time>)")

    up = sub.add_parser("up", help="launch a process set from a compose file")
    launch_args(up)
    up.add_argument(
        "--secure",
        action="store_true",
        help="a user and password per node, a default-deny access control made from what each node declares",
    )
    up.add_argument(
        "--credentials-fd",
        type=int,
        metavar="FD",
        help="--secure: read every local node's and the operator's password from this inherited descriptor "
        "(a JSON object user -> password, e.g. from a secret store) instead of making fresh ones",
    )
    up.add_argument("--host", help="start only this host's services (compose router.hosts) and meet the others")
    _serve_arguments(up, "also stream the run live from a gRPC server")
    up.add_argument("--view", action="store_true", help="--serve on loopback and open a Rerun viewer on it")
    up.add_argument("--certs", help="holostep certs directory: TLS with mTLS between hosts under --secure")
    up.set_defaults(func=cmd_up)

    graph_p = sub.add_parser("graph", help="the process set's nodes and edges, from its declared dataflow")
    graph_p.add_argument("file", help="compose file")
    graph_p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field, as for up")
    graph_p.add_argument("--json", action="store_true", help="one JSON object: nodes and edges")
    graph_p.add_argument("--png", metavar="OUT", help="draw it, producers left of their consumers")
    graph_p.set_defaults(func=cmd_graph)

    run = sub.add_parser("run", help="run a compose file; --inprocess composes every node in one process")
    launch_args(run)
    run.add_argument("--inprocess", action="store_true", help="no Zenoh, one process: the reference run")
    run.set_defaults(func=cmd_run)

    schemas = sub.add_parser("schemas", help="message schemas")
    ssub = schemas.add_subparsers(dest="schemas_command", required=True, metavar="ACTION")
    exp = ssub.add_parser("export", help="write one JSON Schema file per message type")
    exp.add_argument("dir")
    exp.set_defaults(func=cmd_schemas_export)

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
    paper.add_argument("--methods", help="comma-separated methods (default: all; services/experiment/methods.py)")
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

    insp = sub.add_parser("inspect", help="summarise a recording (.rrd): slip, c, gaps, faults, hash")
    insp.add_argument("file", help="a run's recording.rrd")
    insp.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    insp.add_argument("--plot", metavar="DIR", help="write PNG figures like the paper's Fig. 3 and 4")
    insp.add_argument("--view", action="store_true", help="open the recording in the Rerun viewer")
    _serve_arguments(insp, "serve the recording from a gRPC server until Ctrl-C")
    insp.set_defaults(func=cmd_inspect)

    certs_p = sub.add_parser("certs", help="a CA and a certificate per host, for --secure links between hosts")
    certs_p.add_argument("dir", help="where ca.pem, HOST.pem, HOST.key and routers.secret go (kept private)")
    certs_p.add_argument("hosts", nargs="+", metavar="HOST=ADDRESS", help="e.g. plant=10.0.0.1 control=10.0.0.2")
    certs_p.set_defaults(func=cmd_certs)

    estop = sub.add_parser("estop", help="send an e-stop to a running robot")
    estop.add_argument("--robot", required=True, help="robot name (the namespace holostep/<robot>)")
    estop.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="router endpoint, e.g. tcp/127.0.0.1:7447 (see the run dir's router.json)",
    )
    estop.add_argument("--run-dir", help="the run's dir: its router, and under --secure the operator's login")
    estop.add_argument("--reason", default="operator e-stop")
    estop.set_defaults(func=cmd_estop)

    resume = sub.add_parser("resume", help="resume a run safely stopped for a node the launcher restarted")
    resume.add_argument("--robot", required=True, help="robot name (the namespace holostep/<robot>)")
    resume.add_argument("--connect", action="append", metavar="ENDPOINT", help="router endpoint")
    resume.add_argument("--run-dir", help="the run's dir: its router, and under --secure the operator's login")
    resume.add_argument("--reason", default="operator resume")
    resume.set_defaults(func=cmd_resume)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # compose files name modules of the project they live in, as python -m would
    try:
        return args.func(args)
    except (ComposeError, SecurityError, live.LiveError) as exc:
        print(f"holostep: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("holostep: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

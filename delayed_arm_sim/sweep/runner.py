"""``delayed-arm sweep SPEC``: check the spec, run its points on Dask, write DIR.

DIR receives ``spec.yaml`` (the spec as run) with ``base.yaml`` (the base
parameters it names, so that ``delayed-arm sweep DIR/spec.yaml`` reruns the
same sweep anywhere), ``results.csv`` and the figures.  An existing DIR is
refused unless ``--force`` (which replaces what a sweep left there) or
``--resume`` (which runs only the points missing from its results.csv, and
only when its spec.yaml is this spec).
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from delayed_arm_sim.run.output import OutputError, OutputPlan, own_files
from delayed_arm_sim.run.output import parameter_file_text, staged
from delayed_arm_sim.sweep.results import (
    LOST,
    RESULTS_FILE,
    STATUSES,
    ResultsError,
    append_row,
    read_rows,
    row_for,
    write_sorted,
)
from delayed_arm_sim.sweep.spec import SpecError, load_spec

PROG = "delayed-arm sweep"
SPEC_FILE = "spec.yaml"
BASE_FILE = "base.yaml"
BAGS_DIR = "bags"
#: What a sweep writes into DIR; --force removes only these.
SWEEP_FILES = (SPEC_FILE, BASE_FILE, RESULTS_FILE, f".{RESULTS_FILE}.part-*", "sweep_*.png",
               BAGS_DIR)


@dataclass
class SweepOptions:
    spec: Path
    out: Path | None = None
    workers: int | None = None
    scheduler: str | None = None
    resume: bool = False
    force: bool = False
    progress: bool | None = None       # None: when stderr is a terminal
    batch: int = 1                     # points per Dask task
    sets: dict | None = None           # --set KEY=VALUE: key -> VALUE's YAML text
    duration: float | None = None      # --duration: instead of the spec's


class SweepError(RuntimeError):
    """A sweep that cannot be carried out; one line."""


def spec_as_run_text(spec) -> str:
    doc = {"base": BASE_FILE, **spec.as_run()}
    return ("# the sweep as run by delayed-arm sweep; base.yaml holds its base parameters\n"
            + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def prepare_dir(out: Path, spec, resume: bool, force: bool) -> tuple[dict[int, dict], OutputPlan]:
    """Make DIR ready: the rows kept from an earlier run of this sweep (resume),
    and where to write.  ``--force`` writes beside the old sweep, which goes
    only once the new one has a row (``_settle``)."""
    if resume and out.is_dir() and any(out.iterdir()):
        if not (out / SPEC_FILE).is_file():
            raise SweepError(f"{out}: holds no {SPEC_FILE}, so there is no sweep to resume")
        try:
            previous = load_spec(out / SPEC_FILE, check_points=False)
        except SpecError as exc:
            raise SweepError(f"cannot resume: {exc}") from None
        if spec.as_run() != previous.as_run() or spec.base_tree != previous.base_tree:
            raise SweepError(f"{out}: holds another sweep ({SPEC_FILE} differs from "
                             f"{spec.path}); pass --force to replace it")
        results = out / RESULTS_FILE
        try:
            return (read_rows(results, spec.keys) if results.exists() else {}), OutputPlan(out, out)
        except ResultsError as exc:
            raise SweepError(str(exc)) from None
    if own_files(out, SWEEP_FILES, "sweep"):
        if not force:
            raise SweepError(f"{out}: already holds a sweep; pass --resume to complete it "
                             f"or --force to replace it")
        plan = staged(out)
        plan.write_dir.mkdir()
        return {}, plan
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"{out}: cannot create ({exc.strerror})") from None
    return {}, OutputPlan(out, out)


def _settle(plan: OutputPlan, rows) -> bool:
    """A replacing sweep takes the old one's place once it has a row; with none
    (the cluster unreachable, an early Ctrl-C, every point lost) the old sweep
    stays as it was (False)."""
    if any(r["status"] in STATUSES for r in rows.values()):
        plan.commit()
        return True
    plan.abort()
    return False


class _Bar:
    """Points done (the bar), running and failed (its postfix); silent when off."""

    def __init__(self, enabled: bool, total: int, done: int):
        from tqdm import tqdm
        self.failed = self.diverged = 0
        self._bar = tqdm(total=total, initial=done, unit="point", file=sys.stderr,
                         disable=not enabled)

    def point(self, status: str):
        self.failed += status != "ok"
        self.diverged += status == "diverged"
        self._bar.update(1)

    def __call__(self, running: int):
        self._bar.set_postfix_str(f"running {running}, failed {self.failed} "
                                  f"({self.diverged} diverged)")

    def close(self):
        self._bar.close()


def sweep(options: SweepOptions) -> int:
    """Carry out a sweep; the exit status (0: every point has its row and none
    is ``error``; diverged points are results, not failures)."""
    try:
        spec = load_spec(options.spec, sets=options.sets, duration=options.duration)
        out = Path(options.out or Path("runs", "sweeps", Path(options.spec).stem))
        kept, plan = prepare_dir(out, spec, options.resume, options.force)
    except (SpecError, SweepError, OutputError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    try:
        return _sweep(spec, out, plan, kept, options)
    except OSError as exc:                       # a full disk, a read-only or vanished DIR
        plan.abort()                             # replacing: the old sweep stays whole
        print(f"{PROG}: cannot write into {out} ({exc.strerror or exc}); "
              f"what was written stays", file=sys.stderr)
        return 1


def _sweep(spec, out: Path, plan: OutputPlan, kept: dict, options: SweepOptions) -> int:
    from delayed_arm_sim.run.loop import StopRequest
    from delayed_arm_sim.sweep.execute import ClusterError, Interrupted
    work = plan.write_dir
    (work / BASE_FILE).write_text(parameter_file_text(spec.base_tree))
    (work / SPEC_FILE).write_text(spec_as_run_text(spec))
    points = spec.points()
    keys = spec.keys
    rows = {i: r for i, r in kept.items() if i < len(points) and r["status"] != LOST}
    write_sorted(work / RESULTS_FILE, keys, rows)     # drops a row cut short by a kill
    todo = [p for p in points if p.index not in rows]
    if options.resume and kept:
        lost = len(kept) - len(rows)
        print(f"{PROG}: resuming: {len(rows)} of {len(points)} points already in "
              f"{out / RESULTS_FILE}, {len(todo)} to run"
              + (f" ({lost} of them lost to the cluster before)" if lost else ""), file=sys.stderr)
    progress = sys.stderr.isatty() if options.progress is None else options.progress
    started = time.monotonic()
    try:
        # Ctrl-C and SIGTERM set a flag, polled between results; the cluster is
        # then torn down in order (raising inside Dask's calls would not be)
        with StopRequest() as stop:
            if todo:
                _run(spec, work, todo, rows, keys, options, progress, stop)
    except ClusterError as exc:
        _settle(plan, rows)
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    except (Interrupted, KeyboardInterrupt):
        _settle(plan, rows)
        print(f"{PROG}: interrupted; {len(rows)} of {len(points)} points are in "
              f"{out / RESULTS_FILE} (--resume runs the rest)", file=sys.stderr)
        return 130
    replacing = plan.replacing
    if not _settle(plan, rows) and replacing:
        print(f"{PROG}: no point ran ({len(rows)} lost to the Dask cluster); "
              f"{out} is as it was", file=sys.stderr)
        return 1
    write_sorted(out / RESULTS_FILE, keys, rows)
    from delayed_arm_sim.sweep.figures import write_figures
    figures = write_figures(spec, points, rows, out)
    counts = {s: sum(r["status"] == s for r in rows.values()) for s in (*STATUSES, LOST)}
    print(f"sweep of {len(points)} points ({counts['ok']} ok, {counts['diverged']} diverged, "
          f"{counts['error']} error" + (f", {counts[LOST]} lost" if counts[LOST] else "")
          + f") in {time.monotonic() - started:.1f} s -> "
          f"{out / RESULTS_FILE}" + "".join(f", {f.name}" for f in figures))
    for status, what in (("error", "failed"), (LOST, "to run again with --resume")):
        if counts[status]:
            first = next(r for r in rows.values() if r["status"] == status)
            print(f"{PROG}: {counts[status]} points {what}; point {first['point']}: "
                  f"{first['error']}", file=sys.stderr)
    return 1 if counts["error"] or counts[LOST] else 0


def _compile(tree) -> None:
    """The cores compiled once, here, while the workers start (a failure is
    the points' to report)."""
    from delayed_arm_sim.run.headless import compile_cores
    try:
        compile_cores(tree, lambda text: print(f"{PROG}: {text}", file=sys.stderr, flush=True))
    except Exception:
        pass


def _run(spec, out, todo, rows, keys, options, progress, stop) -> None:
    from delayed_arm_sim.sweep.execute import open_client, run_points
    by_index = {p.index: p for p in todo}
    bags = (out / BAGS_DIR).resolve() if spec.bags else None
    jobs = [(p.index, p.tree, spec.duration,
             str(bags / f"point-{p.index:05d}") if bags else None) for p in todo]
    bar = None
    try:
        with open(out / RESULTS_FILE, "a", newline="", encoding="utf-8") as results:
            def on_result(index, result):
                row = row_for(by_index[index], keys, result)
                append_row(results, keys, row)
                rows[index] = row
                bar.point(row["status"])

            compiling = None
            if options.scheduler is None and todo:     # local workers share this cache
                compiling = threading.Thread(target=_compile, args=(todo[0].tree,), daemon=True)
                compiling.start()
            with open_client(options.workers, options.scheduler) as client:
                while compiling is not None and compiling.is_alive() and not stop:
                    compiling.join(0.1)
                bar = _Bar(progress, len(rows) + len(todo), len(rows))
                run_points(client, jobs, on_result, bar, options.batch, stop)
    finally:
        if bar is not None:
            bar.close()

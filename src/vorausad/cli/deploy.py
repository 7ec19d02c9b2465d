"""``vorausad calibrate | monitor``: calibrated alarms and the cell monitor (``vorausad.deploy``)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, TextIO

import click

from vorausad.cli._common import FORMAT_CHOICE, console, err_console, user_errors
from vorausad.errors import ConfigError, ModelFileError


def _set_threads(threads: int | None) -> None:
    if threads is not None:
        import torch

        torch.set_num_threads(threads)


def _same_file(a: str | None, b: str | None) -> bool:
    return bool(a and b) and Path(a).resolve() == Path(b).resolve()  # type: ignore[arg-type]


@click.command("calibrate")
@click.option("--model", required=True, type=click.Path(file_okay=False), help="Model folder from `vorausad train`.")
@click.option("--fpr", type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True), default=None,
              help="Target false-alarm rate per normal cycle (e.g. 0.01).")
@click.option("--normals", type=click.Path(dir_okay=False), default=None,
              help="File of normal cycles the model was not trained on (else: hold out training normals and refit).")
@click.option("--data", type=click.Path(dir_okay=False), default=None,
              help="Training file for the hold-out (default: the file the model was trained on).")
@click.option("--holdout", type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True), default=0.2, show_default=True,
              help="Share of the training normals held out for calibration (the model is refitted on the rest).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the hold-out and of the online split.")
@click.option("--online/--no-online", default=True, show_default=True,
              help="Also calibrate the per-elapsed-time threshold (1nn, mvt-flow).")
@click.option("--session", type=click.Path(dir_okay=False), default=None,
              help="Recalibrate for a new recording session from this file's first --first normal cycles.")
@click.option("--first", "first_k", type=click.IntRange(min=1), default=5, show_default=True,
              help="With --session: normal cycles used, in file order.")
@click.option("--offsets/--no-offsets", default=False, show_default=True,
              help="With --session: also remove the session's signal offsets (helps PCA little, hurts MVT-Flow).")
@click.option("--shift/--no-shift", default=True, show_default=True, help="With --session: shift the threshold.")
@click.option("--format", "fmt", type=FORMAT_CHOICE, default="auto", show_default=True, help="Layout of the data file.")
@click.option("--threads", type=click.IntRange(min=1), default=None, help="torch CPU threads.")
@user_errors
def calibrate(model: str, fpr: float | None, normals: str | None, data: str | None, holdout: float, seed: int, online: bool,
              session: str | None, first_k: int, offsets: bool, shift: bool, fmt: str, threads: int | None) -> None:
    """Set the model's alarm threshold at a false-alarm rate (split conformal), or recalibrate it for a new session."""
    from vorausad.benchmark.single import load_model, save_model, update_scaler
    from vorausad.cli.models import _load_for_model
    from vorausad.deploy.calibrate import calibrate as run_calibration
    from vorausad.deploy.calibrate import concat
    from vorausad.deploy.conformal import load_calibration, save_calibration
    from vorausad.deploy.drift import apply_recalibration, recalibrate, shifted_scaler

    _set_threads(threads)
    det, scaler, trained_on = load_model(model)
    if scaler is None:
        raise ModelFileError(f"{model} has no scaler.json; retrain it with `vorausad train`")
    if session is not None:
        if fpr is not None or normals is not None:
            raise ConfigError("--session recalibrates an existing calibration; it takes no --fpr / --normals")
        cal = load_calibration(model)
        if cal is None:
            raise ModelFileError(f"{model} is not calibrated yet; run `vorausad calibrate --fpr ...` first")
        det, ds = _load_for_model(model, session, fmt, None)
        cycles = concat(ds.train, ds.test)
        cycles = cycles[cycles.normal]
        cycles = cycles[cycles.sample_id.argsort(kind="stable")[:first_k]]
        rec = recalibrate(det, cal, cycles, offsets=offsets, shift=shift)
        new = apply_recalibration(cal, rec, {"session": str(session), "samples": [int(s) for s in cycles.sample_id]})
        if offsets:
            update_scaler(model, shifted_scaler(scaler, rec.offset))
        save_calibration(new, model)
        console.print(f"recalibrated on {rec.k} cycles of {session}: threshold {cal.threshold:.6g} -> {rec.threshold:.6g}"
                      f"{', offsets removed' if offsets else ''} -> {model}")
        return
    if fpr is None:
        raise ConfigError("give --fpr RATE (e.g. --fpr 0.01)")
    if normals is not None:
        det, ds = _load_for_model(model, normals, fmt, None)
        own = _same_file(normals, trained_on.get("path"))
        cycles = ds.test if own else concat(ds.train, ds.test)  # the training file's train split was seen in training
        with console.status(f"scoring {int(cycles.normal.sum())} normal cycles", spinner="dots"):
            res = run_calibration(det, fpr, normals=cycles, online=online, seed=seed,
                                  source={"file": str(normals), "splits": "test" if own else "all"})
    else:
        path = data or trained_on.get("path")
        if not path:
            raise ConfigError("the model folder does not say which file it was trained on: pass --data FILE or --normals FILE")
        det, ds = _load_for_model(model, path, fmt, None)
        with console.status(f"refitting {det.name} on {1 - holdout:.0%} of {len(ds.train)} training cycles", spinner="dots"):
            res = run_calibration(det, fpr, train=ds.train, fraction=holdout, seed=seed, online=online, source={"file": str(path)})
        save_model(res.detector, model, scaler, {**trained_on, "refitted_for_calibration": res.calibration.source})
    path_out = save_calibration(res.calibration, model)
    cal = res.calibration
    extra = " and the online threshold" if cal.online is not None else ""
    console.print(f"threshold {cal.threshold:.6g} at false-alarm rate {cal.alpha:g} from {cal.n_calibration} normal cycles"
                  f"{extra} -> {path_out}")


class _View:
    """The live rich view: what the monitor has seen so far (rendered by rich's refresh thread)."""

    def __init__(self, monitor: Any, source: str) -> None:
        self.monitor, self.source = monitor, source
        self.last_cycle: dict[str, Any] | None = None
        self.last_alarm: dict[str, Any] | None = None
        self.status = "connecting" if source.startswith("opc.tcp") else "replaying"

    def update(self, event: dict[str, Any]) -> None:
        kind = event["event"]
        if kind == "cycle":
            self.last_cycle = event
        elif kind == "alarm":
            self.last_alarm = event
        elif kind in ("disconnected", "reconnected"):
            self.status = kind

    def __rich__(self) -> Any:
        from rich.table import Table

        m = self.monitor
        t = Table(title=f"vorausad monitor: {self.source} ({self.status})", show_header=False)
        t.add_column(style="bold")
        t.add_column()
        cur = m.current
        t.add_row("cycles / alarms", f"{m.cycles} / {m.alarms}")
        t.add_row("current cycle", "-" if cur is None else f"{cur.cycle}: {cur.rows} rows, score {cur.last_score:.4g}")
        if self.last_cycle is not None:
            c = self.last_cycle
            t.add_row("last cycle", f"{c['cycle']}: score {c['score']:.4g} / {c['threshold']:.4g}"
                                    f"{'  ALARM' if c['alarm'] else ''}")
        if self.last_alarm is not None:
            a = self.last_alarm
            sigs = ", ".join(s["signal"] for s in a["top_signals"])
            t.add_row("last alarm", f"cycle {a['cycle']} at {a['time']:.2f} s: {a['score']:.4g} > {a['threshold']:.4g} ({sigs})")
        return t


@click.command("monitor")
@click.option("--model", required=True, type=click.Path(file_okay=False), help="Calibrated model folder.")
@click.option("--replay", type=click.Path(dir_okay=False), default=None, help="Parquet file (official or generic layout) to play.")
@click.option("--speed", type=click.FloatRange(min=0.0), default=1.0, show_default=True,
              help="Replay at this multiple of the file's rate (0 = as fast as possible).")
@click.option("--opcua", "url", default=None, help="OPC UA server, opc.tcp://HOST:PORT.")
@click.option("--nodes", type=click.Path(dir_okay=False), default=None, help="With --opcua: JSON node map (cycle + signals).")
@click.option("--divider", type=click.IntRange(min=1), default=None,
              help="With --opcua: keep every k-th row of a cycle (default: the model's frequency divider).")
@click.option("--max-cycles", type=click.IntRange(min=1), default=None, help="Stop after this many cycles.")
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True), default=None, help="With --opcua: stop after SECONDS.")
@click.option("--reconnect", "reconnect_s", type=click.FloatRange(min=0.0), default=1.0, show_default=True,
              help="With --opcua: seconds between reconnection attempts.")
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="Write the JSON lines here (default: stdout).")
@click.option("--view/--no-view", default=True, show_default=True, help="Live view on stderr (only on a terminal).")
@click.option("--threads", type=click.IntRange(min=1), default=1, show_default=True, help="torch CPU threads.")
@user_errors
def monitor(model: str, replay: str | None, speed: float, url: str | None, nodes: str | None, divider: int | None,
            max_cycles: int | None, duration: float | None, reconnect_s: float, out: str | None, view: bool, threads: int) -> None:
    """Score a replayed file or a live OPC UA stream row by row; alarms and cycles as JSON lines."""
    from vorausad.benchmark.single import load_model
    from vorausad.deploy.conformal import load_calibration
    from vorausad.deploy.monitor import CycleMonitor, divider_for, replay_rows
    from vorausad.deploy.monitor import replay as run_replay

    _set_threads(threads)
    if (replay is None) == (url is None):
        raise ConfigError("give either --replay FILE or --opcua URL (with --nodes MAP.json)")
    if url is not None and nodes is None:
        raise ConfigError("--opcua needs --nodes MAP.json (the node id of every signal and of the cycle signal)")
    det, scaler, trained_on = load_model(model)
    if scaler is None:
        raise ModelFileError(f"{model} has no scaler.json; retrain it with `vorausad train`")
    cal = load_calibration(model)
    if cal is None:
        raise ModelFileError(f"{model} is not calibrated; run `vorausad calibrate --model {model} --fpr RATE` first")
    if replay is not None:
        hz, rows = replay_rows(replay, det.signal_names_)
        k = divider_for(hz, det.hz_)
    else:
        from vorausad.deploy.opcua import NodeMap

        node_map = NodeMap.read(nodes, det.signal_names_)  # type: ignore[arg-type]
        k = int(divider if divider is not None else trained_on.get("frequency_divider", 1))
    mon = CycleMonitor(det, scaler, cal, divider=k)
    sink: TextIO = sys.stdout if out is None else open(out, "w")  # noqa: SIM115 - closed below
    live_view = _View(mon, replay or url or "")

    def emit(event: dict[str, Any]) -> None:
        sink.write(json.dumps(event) + "\n")
        sink.flush()
        live_view.update(event)

    from contextlib import nullcontext

    from rich.live import Live

    show = view and err_console.is_terminal
    try:
        with Live(live_view, console=err_console, refresh_per_second=4) if show else nullcontext():
            if replay is not None:
                run_replay(mon, rows, emit, hz=hz, speed=speed, max_cycles=max_cycles)
            else:
                import asyncio

                from vorausad.deploy.opcua import monitor_opcua

                asyncio.run(monitor_opcua(url, node_map, mon, emit, max_cycles=max_cycles, duration_s=duration,  # type: ignore[arg-type]
                                          reconnect_s=reconnect_s))
                gap = mon.abandon("stopped")
                if gap is not None:
                    emit(gap)
    finally:
        if out is not None:
            sink.close()
    if out is not None:
        console.print(f"{mon.cycles} cycles, {mon.alarms} alarms -> {out}")


COMMANDS = (calibrate, monitor)

"""``vorausad calibrate / score / monitor``: replayed and live (a local asyncua server) streams."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from conftest import write_official_parquet

from vorausad.cli.main import cli

asyncua = pytest.importorskip("asyncua")


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """(file, model folder): 1-NN on the axis-1 signals of a small official-layout file,
    calibrated at 10 % on half of its training normals (the other half is refitted)."""
    d = tmp_path_factory.mktemp("cell")
    f = write_official_parquet(d / "cell.parquet", n_train=40, n_test_normal=12, anomalies_per_category=3, n_steps=60, seed=0)
    run = CliRunner()
    res = run.invoke(cli, ["train", "--data", str(f), "--method", "1nn", "--out", str(d / "m"), "--signals", "axis1"])
    assert res.exit_code == 0, res.output
    res = run.invoke(cli, ["calibrate", "--model", str(d / "m"), "--fpr", "0.1", "--holdout", "0.5"])
    assert res.exit_code == 0, res.output
    assert "threshold" in res.output and (d / "m" / "calibration.json").is_file()
    return f, d / "m"


def _lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def _labels(f: Path) -> dict[int, bool]:
    t = pq.read_table(f, columns=["sample", "anomaly"]).to_pandas().groupby("sample")["anomaly"].first()
    return {int(k): bool(v) for k, v in t.items()}


def _file_cycle_rows(path: Path) -> np.ndarray:
    """(cycles,) rows of each cycle of an official-layout file, by its ``sample`` column."""
    return np.bincount(pq.read_table(path, columns=["sample"]).column("sample").to_numpy())


def _replay(cell) -> list[dict]:
    f, m = cell
    res = CliRunner().invoke(cli, ["monitor", "--model", str(m), "--replay", str(f), "--speed", "0", "--no-view"])
    assert res.exit_code == 0, res.output
    return _lines(res.output)


def test_score_adds_the_alarm_column(cell, tmp_path) -> None:
    f, m = cell
    res = CliRunner().invoke(cli, ["score", "--model", str(m), "--data", str(f), "--out", str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    header, *rows = (tmp_path / "s.csv").read_text().splitlines()
    assert header.endswith(",score,alarm")
    alarms = {r.split(",")[2]: [] for r in rows}
    for r in rows:
        parts = r.split(",")
        if parts[1] == "test":
            alarms[parts[2]].append(parts[-1] == "True")
    assert np.mean(alarms["True"]) >= 0.8 and np.mean(alarms["False"]) <= 0.3


def test_replay_alarms_on_anomalies_and_not_on_most_normals(cell) -> None:
    f, _ = cell
    events = _replay(cell)
    cycles = {e["cycle"]: e for e in events if e["event"] == "cycle"}
    labels = _labels(f)
    assert set(cycles) == set(labels)
    test_anom = [cycles[s]["alarm"] for s, a in labels.items() if a]
    test_norm = [cycles[s]["alarm"] for s, a in labels.items() if not a and s >= 40]
    assert np.mean(test_anom) >= 0.8 and np.mean(test_norm) <= 0.3
    alarms = [e for e in events if e["event"] == "alarm"]
    assert alarms and {"cycle", "time", "score", "threshold", "top_signals"} <= set(alarms[0])
    assert all(a["score"] > a["threshold"] for a in alarms)
    assert all(len(a["top_signals"]) == 3 and a["top_signals"][0]["signal"].endswith("_1") for a in alarms)
    # online: many anomalies are flagged before their cycle ends (0.6 s)
    assert np.mean([a["time"] < 0.6 for a in alarms if labels[a["cycle"]]]) >= 0.5


#: The simulated cell's recording plan: 28 training normals, 8 test normals and three anomalies
#: each of a switched-off gripper, an invalid gripping position and a miscommutation.
SIM_PLAN = [(12, 72)] * 28 + [(12, 73)] * 8 + [(5, 45)] * 3 + [(9, 61)] * 3 + [(10, 62)] * 3


@pytest.fixture(scope="module")
def sim_cell(tmp_path_factory):
    """(file, models): the simulator's cell of ``SIM_PLAN`` (1,000-1,170 rows per cycle at
    100 Hz, one recording session) and 1-NN models on all 130 signals ("m") and on axis 1's
    signals ("axis1"), each calibrated at 20 % on half of the training normals (14 cycles: at
    10 % the conformal rank would be their maximum)."""
    from vorausad.simulate.cycle import CycleSpec, simulate_cycles
    from vorausad.simulate.writer import write_cycles

    d = tmp_path_factory.mktemp("sim-cell")
    specs = [CycleSpec(i, c, s, np.random.SeedSequence(11, spawn_key=(i,))) for i, (c, s) in enumerate(SIM_PLAN)]
    f = write_cycles(d / "sim.parquet", [simulate_cycles(specs)])
    run = CliRunner()
    models = {}
    for name, extra in (("m", []), ("axis1", ["--signals", "axis1"])):
        res = run.invoke(cli, ["train", "--data", str(f), "--method", "1nn", "--out", str(d / name), *extra])
        assert res.exit_code == 0, res.output
        res = run.invoke(cli, ["calibrate", "--model", str(d / name), "--fpr", "0.2", "--holdout", "0.5"])
        assert res.exit_code == 0, res.output
        models[name] = d / name
    return f, models


def test_replay_of_a_simulated_cell_alarms_on_its_anomalies(sim_cell) -> None:
    """The simulator's cell, not synthetic curves, 1-NN on all 130 signals, replayed row by row."""
    f, models = sim_cell
    plan = SIM_PLAN
    run = CliRunner()
    res = run.invoke(cli, ["monitor", "--model", str(models["m"]), "--replay", str(f), "--speed", "0", "--no-view"])
    assert res.exit_code == 0, res.output
    events = _lines(res.output)
    cycles = {e["cycle"]: e for e in events if e["event"] == "cycle"}
    assert set(cycles) == set(range(len(plan)))
    assert [cycles[i]["rows"] for i in range(len(plan))] == _file_cycle_rows(f).tolist()
    # version 7: invalid-gripping cycles run to 1,239 rows (the real file's longest cycle: 1,164)
    assert all(1000 <= cycles[i]["rows"] <= 1260 for i in cycles)
    anomalous = [cycles[i]["alarm"] for i, (c, _) in enumerate(plan) if c != 12]
    test_normal = [cycles[i]["alarm"] for i, (c, s) in enumerate(plan) if s == 73]
    # calibrated at 20 % on 14 cycles (the threshold is their 12th score): a new normal alarms
    # with a Beta(3, 12) probability, so of 8 test normals 4 or more alarm with probability 9.6 %
    # (beta-binomial); at most 3 (version 10 gives 2, version 11 3, version 12 1, version 13 0,
    # version 21 1; benchmarks/replay_alarm_counts.py). The anomalies: a detector that scored them
    # like normals would alarm on 6 or more of the 9 with probability 1.7 % (the same
    # beta-binomial), so at least 6 (versions 13-20 gave 8, version 21 6: its torque sensors'
    # angle profile makes two invalid-gripping cycles and one miscommutation miss in this small
    # cell, while 1-NN's full-scale AUROCs of those categories stay 95.4 / 83.9 %, version 20's
    # 96.1 / 85.1)
    assert sum(anomalous) >= 6 and sum(test_normal) <= 3
    # every anomalous cycle that alarms does so while it runs, not only at its end
    first = {e["cycle"]: e["time"] for e in reversed(events) if e["event"] == "alarm"}
    assert all(i in first and first[i] < cycles[i]["duration"] for i, (c, _) in enumerate(plan) if c != 12 and cycles[i]["alarm"])


def test_bad_input_is_one_error_line(cell, tmp_path) -> None:
    f, m = cell
    run = CliRunner()
    res = run.invoke(cli, ["monitor", "--model", str(m), "--opcua", "opc.tcp://127.0.0.1:1", "--nodes", str(tmp_path / "no.json")])
    assert res.exit_code == 2 and res.output.strip().startswith("error: node map not found")
    bad = tmp_path / "map.json"
    bad.write_text(json.dumps({"cycle": "ns=2;s=c", "signals": {"motor_iq_1": "ns=2;s=x"}}))
    res = run.invoke(cli, ["monitor", "--model", str(m), "--opcua", "opc.tcp://127.0.0.1:1", "--nodes", str(bad)])
    assert res.exit_code == 2 and "do not match the model" in res.output and len(res.output.strip().splitlines()) == 1
    res = run.invoke(cli, ["calibrate", "--model", str(m), "--fpr", "0.001", "--normals", str(f)])
    assert res.exit_code == 2 and "needs at least 999 calibration cycles" in res.output


# -- a local OPC UA server publishing the file's rows -------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cell:
    """An asyncua server on 127.0.0.1 in its own thread; ``publish`` writes rows with one source
    timestamp per row (as a controller sample would), the cycle node carrying the sample id."""

    def __init__(self, port: int, signals: tuple[str, ...]) -> None:
        self.url = f"opc.tcp://127.0.0.1:{port}"
        self.signals = signals
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.server = None
        self.stamp = datetime(2026, 1, 1, tzinfo=UTC)

    def call(self, coro, timeout: float = 30.0):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    async def _start(self) -> None:
        from asyncua import Server, ua

        server = Server()
        await server.init()
        server.set_endpoint(self.url)
        idx = await server.register_namespace("urn:vorausad:test-cell")
        robot = await server.nodes.objects.add_object(ua.NodeId("Robot", idx), "Robot")
        self.nodes = {}
        for name in ("cycle", *self.signals):
            self.nodes[name] = await robot.add_variable(ua.NodeId(name, idx), name, 0.0)
        self.idx = idx
        await server.start()
        self.server = server

    async def _stop(self) -> None:
        await self.server.stop()
        self.server = None

    async def _subscribed(self, timeout: float) -> None:
        # until a subscription monitors every node: the subscription exists before its items
        # (the client creates them in a second request), and a row written in between is lost
        end = time.monotonic() + timeout
        while not any(len(sub.monitored_item_srv._monitored_items) >= len(self.nodes)
                      for sub in self.server.iserver.subscription_service.subscriptions.values()):
            if time.monotonic() > end:
                raise TimeoutError("the monitor did not subscribe to every node")
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.3)

    async def _publish(self, table, samples) -> None:
        from asyncua import ua

        sample = table["sample"]
        cols = [np.asarray(table[s], dtype=np.float64) for s in self.signals]
        for i in np.flatnonzero(np.isin(sample, samples)):
            self.stamp += timedelta(milliseconds=10)
            for name, value in (("cycle", float(sample[i])), *((s, c[i]) for s, c in zip(self.signals, cols))):
                dv = ua.DataValue(ua.Variant(float(value), ua.VariantType.Double), SourceTimestamp=self.stamp)
                await self.server.write_attribute_value(self.nodes[name].nodeid, dv)
            if i % 20 == 0:
                await asyncio.sleep(0)

    def close(self) -> None:
        """Stop the server if it runs, then its event loop."""
        if self.server is not None:
            self.call(self._stop())
        self.loop.call_soon_threadsafe(self.loop.stop)

    def node_map(self, path: Path) -> Path:
        path.write_text(json.dumps({"cycle": f"ns={self.idx};s=cycle",
                                    "signals": {s: f"ns={self.idx};s={s}" for s in self.signals}}))
        return path


def _signals(m: Path) -> tuple[str, ...]:
    return tuple(json.loads((m / "model.json").read_text())["signal_names"])


def _table(f: Path, signals) -> dict:
    t = pq.read_table(f, columns=["sample", *signals])
    return {c: t[c].to_numpy() for c in t.column_names}


def _run_monitor(args: list[str], box: dict) -> threading.Thread:
    def target() -> None:
        box["result"] = CliRunner().invoke(cli, args)

    th = threading.Thread(target=target, daemon=True)
    th.start()
    return th


def test_opcua_monitor_alarms_as_the_replay_does_and_reconnects(cell, tmp_path) -> None:
    f, m = cell
    signals = _signals(m)
    table = _table(f, signals)
    test_samples = [int(s) for s in sorted(set(table["sample"])) if s >= 40]
    first, second = test_samples[:8], test_samples[8:16]
    srv = Cell(_free_port(), signals)
    srv.call(srv._start())
    nodes = srv.node_map(tmp_path / "map.json")
    out = tmp_path / "alarms.jsonl"
    box: dict = {}
    # 8 cycles before the drop, 7 after (the first cycle after a reconnect ends with the next one)
    th = _run_monitor(["monitor", "--model", str(m), "--opcua", srv.url, "--nodes", str(nodes), "--max-cycles", "14",
                       "--reconnect", "0.2", "--duration", "90", "--out", str(out), "--no-view"], box)
    try:
        srv.call(srv._subscribed(20))
        srv.call(srv._publish(table, first + second[:1]))  # the first row of the next cycle ends the 8th
        end = time.monotonic() + 20
        while time.monotonic() < end and sum('"cycle"' in ln and '"event": "cycle"' in ln for ln in _read(out)) < 8:
            time.sleep(0.1)
        srv.call(srv._stop())  # the connection drops
        time.sleep(1.0)
        srv.call(srv._start())  # the server is back on the same port
        srv.call(srv._subscribed(20))
        srv.call(srv._publish(table, second))
        th.join(60)
        assert not th.is_alive(), "the monitor did not stop"
    finally:
        srv.close()
    res = box["result"]
    assert res.exit_code == 0, res.output
    events = [json.loads(line) for line in _read(out)]
    kinds = [e["event"] for e in events]
    assert "disconnected" in kinds and "reconnected" in kinds
    live = {e["cycle"]: e for e in events if e["event"] == "cycle"}
    replayed = {e["cycle"]: e for e in _replay(cell) if e["event"] == "cycle"}
    assert set(first) <= set(live) and kinds.count("cycle") == 14
    _assert_as_replayed(live, replayed)


def test_opcua_monitor_keeps_a_connection_through_a_slow_answer(cell, tmp_path) -> None:
    """A server that answers one read of its state 3 s late (a busy controller, or a busy machine
    running the monitor) has not gone away: the monitor's health check allows 4 s per answer and
    3 misses, so no cycle may be dropped for it. asyncua's own watchdog, with its default 1 s
    probe, tore such a connection down ("client is disconnected") and the cycles in flight were lost."""
    from asyncua.common.callback import CallbackType

    f, m = cell
    signals = _signals(m)
    table = _table(f, signals)
    samples = [int(s) for s in sorted(set(table["sample"])) if s >= 40][:7]
    srv = Cell(_free_port(), signals)
    srv.call(srv._start())
    stalled: list[float] = []

    async def stall_once(event, _dispatcher) -> None:
        reads = event.request_params.NodesToRead
        if not stalled and any(r.NodeId.Identifier == 2259 and r.NodeId.NamespaceIndex == 0 for r in reads):  # ServerState
            stalled.append(time.monotonic())
            await asyncio.sleep(3.0)

    nodes = srv.node_map(tmp_path / "map.json")
    out = tmp_path / "alarms.jsonl"
    box: dict = {}
    th = _run_monitor(["monitor", "--model", str(m), "--opcua", srv.url, "--nodes", str(nodes), "--max-cycles", str(len(samples) - 1),
                       "--reconnect", "0.2", "--duration", "120", "--out", str(out), "--no-view"], box)
    try:
        srv.call(srv._subscribed(60))
        srv.call(srv._publish(table, samples[:3]))
        srv.loop.call_soon_threadsafe(srv.server.iserver.callback_service.addListener, CallbackType.PreRead, stall_once)
        end = time.monotonic() + 30
        while not stalled and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(3.5)  # the stall is over
        srv.call(srv._publish(table, samples[3:]))
        th.join(150)
        assert not th.is_alive(), "the monitor did not stop"
    finally:
        srv.close()
    assert stalled, "the monitor never read the server's state"
    res = box["result"]
    assert res.exit_code == 0, res.output
    kinds = [json.loads(line)["event"] for line in _read(out)]
    assert "disconnected" not in kinds and "gap" not in kinds[:-1], kinds
    assert kinds.count("cycle") == len(samples) - 1


def test_opcua_monitor_on_a_simulated_cell_scores_as_its_replay(sim_cell, tmp_path) -> None:
    """A simulated cell's rows (1,000-1,170 per cycle) published over OPC UA: two test normals and
    one cycle of each anomaly, then the next cycle to end the last; the monitor (1-NN on axis 1's
    21 signals) scores every cycle as the replay of the file does and alarms on the anomalies
    while they run. A simulated cell's signals hold their values at standstill, so this also
    checks that a sample repeating the previous value is still reported (it was not with OPC
    UA's default data-change trigger, and no row completed)."""
    f, models = sim_cell
    m = models["axis1"]
    signals = _signals(m)
    table = _table(f, signals)
    published = [28, 29, 36, 39, 42]
    srv = Cell(_free_port(), signals)
    srv.call(srv._start())
    nodes = srv.node_map(tmp_path / "map.json")
    out = tmp_path / "alarms.jsonl"
    box: dict = {}
    th = _run_monitor(["monitor", "--model", str(m), "--opcua", srv.url, "--nodes", str(nodes), "--max-cycles", str(len(published)),
                       "--duration", "400", "--out", str(out), "--no-view"], box)
    try:  # the monitor stops at --max-cycles; the long --duration only bounds a hang (with the CPU shared it took over 120 s)
        srv.call(srv._subscribed(60))
        srv.call(srv._publish(table, [*published, 43]), timeout=240)
        th.join(300)
        assert not th.is_alive(), "the monitor did not stop"
    finally:
        srv.close()
    res = box["result"]
    assert res.exit_code == 0, res.output
    events = [json.loads(line) for line in _read(out)]
    live = {e["cycle"]: e for e in events if e["event"] == "cycle"}
    replayed = {e["cycle"]: e for e in _replay((f, m)) if e["event"] == "cycle"}
    assert sorted(live) == published
    file_rows = _file_cycle_rows(f)
    assert all(e["rows"] == file_rows[c] and 1000 <= e["rows"] <= 1260 for c, e in live.items())  # version 7: up to 1,239
    _assert_as_replayed(live, replayed)
    first_alarm = {e["cycle"]: e["time"] for e in reversed(events) if e["event"] == "alarm"}
    alarmed = [s for s in (36, 39, 42) if live[s]["alarm"]]
    assert len(alarmed) >= 2 and all(first_alarm[s] < live[s]["duration"] for s in alarmed)


def _assert_as_replayed(live: dict[int, dict], replayed: dict[int, dict]) -> None:
    """Every live cycle has the replay's rows, score and verdict, with no value filled in."""
    for s, e in live.items():
        assert e["rows"] == replayed[s]["rows"] and e["filled"] == 0
        assert e["score"] == pytest.approx(replayed[s]["score"], rel=1e-9)
        assert e["alarm"] == replayed[s]["alarm"]


def _read(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.is_file() else []


def test_unknown_node_is_one_error_line(cell, tmp_path) -> None:
    _, m = cell
    signals = _signals(m)
    srv = Cell(_free_port(), signals)
    srv.call(srv._start())
    try:
        nodes = json.loads(srv.node_map(tmp_path / "map.json").read_text())
        nodes["signals"][signals[0]] = f"ns={srv.idx};s=no_such_node"
        (tmp_path / "bad.json").write_text(json.dumps(nodes))
        box: dict = {}
        th = _run_monitor(["monitor", "--model", str(m), "--opcua", srv.url, "--nodes", str(tmp_path / "bad.json"),
                           "--duration", "20", "--no-view"], box)
        th.join(30)
    finally:
        srv.call(srv._stop())
        srv.loop.call_soon_threadsafe(srv.loop.stop)
    res = box["result"]
    assert res.exit_code == 2, res.output
    assert res.output.strip().startswith("error: unknown OPC UA node") and "no_such_node" in res.output

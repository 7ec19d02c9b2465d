"""Live rows from a robot's OPC UA server (``asyncua`` client), for ``deploy.monitor``.

The node map (``--nodes MAP.json``) names the server's variable for every model signal and the
cycle-start signal::

    {"cycle": "ns=2;s=Robot/CycleCounter",
     "signals": {"motor_iq_1": "ns=2;s=Robot/Axis1/MotorCurrent", ...}}

``cycle`` is any variable whose value changes when a new cycle starts (a cycle counter, the
program's cycle id); OPC 40010 (Robotics) models axes and motors but no cycle, so it is the
cell's own. The map must name exactly the model's signals: a missing or an extra one is one
error. Every node is read once after connecting; an unknown node id is one error.

Rows: the client subscribes to all the nodes (queue per monitored item, so no sample is lost
between two publish cycles; data-change trigger status-value-timestamp, so a sample that repeats
the previous value is reported too) and groups the notifications by their *source timestamp*: the
values one controller sample wrote carry one timestamp. A row is complete when every node has
reported for it; when a later row completes first, the earlier ones go out with what they have
and the missing values are NaN, which the monitor's NaN policy fills.

Reconnection: a lost connection (the periodic read of the server's state fails or times out)
closes the client, drops the cycle in progress (its rows during the outage are gone: a ``gap``
event) and connects again every ``reconnect_s`` seconds, subscribing from scratch, which also
covers a server that restarted (its old session and subscriptions are gone; asyncua's own
``auto_reconnect`` restores a session, not a restarted server's address space). The first
connection must succeed: a wrong address is one error, not a retry loop.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vorausad.deploy.monitor import CycleMonitor, Event, expand
from vorausad.errors import ConfigError, DataError


@dataclass(frozen=True)
class NodeMap:
    """Node ids of the cycle signal and of each model signal (in the model's order)."""

    cycle: str
    signals: tuple[tuple[str, str], ...]

    @classmethod
    def read(cls, path: str | os.PathLike[str], model_signals: tuple[str, ...]) -> NodeMap:
        """Parse ``MAP.json`` and check it names exactly ``model_signals``."""
        src = Path(path)
        if not src.is_file():
            raise DataError(f"node map not found: {src}")
        try:
            obj = json.loads(src.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(f"{src} is not JSON: {exc}") from None
        if not isinstance(obj, dict) or not isinstance(obj.get("cycle"), str) or not isinstance(obj.get("signals"), dict):
            raise DataError(f'{src} must hold {{"cycle": NODE_ID, "signals": {{SIGNAL: NODE_ID, ...}}}}')
        given = {str(k): str(v) for k, v in obj["signals"].items()}
        missing = [s for s in model_signals if s not in given]
        extra = sorted(set(given) - set(model_signals))
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"missing {', '.join(missing[:4])}" + (f" and {len(missing) - 4} more" if len(missing) > 4 else ""))
            if extra:
                parts.append(f"not in the model {', '.join(extra[:4])}" + (f" and {len(extra) - 4} more" if len(extra) > 4 else ""))
            raise DataError(f"the node map's signals do not match the model's {len(model_signals)}: " + "; ".join(parts))
        return cls(obj["cycle"], tuple((s, given[s]) for s in model_signals))


class RowAssembler:
    """Notifications (node index, source timestamp, value) -> rows in timestamp order.

    Index 0 is the cycle node, 1..S the signals. ``on_row(cycle, values (S,))`` gets each row.
    """

    def __init__(self, n_signals: int, on_row: Callable[[Any, np.ndarray], None]) -> None:
        self.n = n_signals + 1
        self.on_row = on_row
        self.pending: dict[Any, list[Any]] = {}  # timestamp -> [count, values (n,) object]
        self.last_cycle: Any = None
        self.last_emitted: Any = None
        self.late = 0

    def add(self, index: int, stamp: Any, value: Any) -> None:
        if self.last_emitted is not None and stamp <= self.last_emitted:
            self.late += 1  # a value for a row already emitted: too late to use
            return
        entry = self.pending.get(stamp)
        if entry is None:
            entry = self.pending[stamp] = [0, [None] * self.n]
        if entry[1][index] is None:
            entry[0] += 1
        entry[1][index] = value
        if entry[0] == self.n:
            self._emit_until(stamp)

    def _emit_until(self, stamp: Any) -> None:
        for ts in sorted(t for t in self.pending if t <= stamp):
            _, vals = self.pending.pop(ts)
            self._emit(ts, vals)

    def flush(self) -> None:
        """Emit every pending row (the stream stopped)."""
        for ts in sorted(self.pending):
            self._emit(ts, self.pending.pop(ts)[1])

    def drop(self) -> None:
        self.pending.clear()

    def _emit(self, stamp: Any, vals: list[Any]) -> None:
        self.last_emitted = stamp
        cycle = vals[0] if vals[0] is not None else self.last_cycle
        if isinstance(cycle, float) and cycle.is_integer():
            cycle = int(cycle)  # a counter published as a Double
        self.last_cycle = cycle
        row = np.array([math.nan if v is None else _number(v) for v in vals[1:]], dtype=np.float64)
        self.on_row(cycle, row)


def _number(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


class _Handler:
    def __init__(self, index: dict[str, int], assembler: RowAssembler) -> None:
        self.index, self.assembler = index, assembler

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        dv = data.monitored_item.Value
        stamp = dv.SourceTimestamp or dv.ServerTimestamp
        self.assembler.add(self.index[node.nodeid.to_string()], stamp, val)


async def _check_nodes(client: Any, nodes: list[Any], names: list[str], url: str) -> None:
    from asyncua import ua

    for node, name in zip(nodes, names):
        try:
            await node.read_data_value()
        except ua.UaStatusCodeError as exc:
            raise DataError(f"unknown OPC UA node {node.nodeid.to_string()} ({name}) on {url}: {type(exc).__name__}") from None


async def monitor_opcua(url: str, node_map: NodeMap, monitor: CycleMonitor, emit: Callable[[Event], None], *,
                        max_cycles: int | None = None, duration_s: float | None = None, reconnect_s: float = 1.0,
                        publish_ms: float = 20.0, queue: int = 100_000, timeout_s: float = 4.0,
                        check_s: float = 0.25, misses: int = 3, quiet: bool = True) -> dict[str, int]:
    """Subscribe to ``node_map`` on ``url`` and feed the rows to ``monitor`` until ``max_cycles``
    cycles ended or ``duration_s`` passed (None: forever). Returns counters (reconnects, late).

    The connection counts as lost after ``misses`` health checks in a row (a read of the server's
    state every ``check_s`` seconds) failed or took longer than ``timeout_s``: one slow answer on
    a busy machine is not a lost connection. ``quiet`` keeps asyncua's own log lines (its
    reconnection tracebacks) off stderr: the ``disconnected`` / ``reconnected`` events say it.
    """
    import logging

    from asyncua import Client, ua

    if quiet:
        logging.getLogger("asyncua").setLevel(logging.CRITICAL)

    if max_cycles is not None and max_cycles < 1:
        raise ConfigError("max_cycles must be >= 1")
    loop = asyncio.get_running_loop()
    deadline = None if duration_s is None else loop.time() + float(duration_s)
    done = asyncio.Event()
    counters = {"reconnects": 0, "late": 0}

    def on_row(cycle: Any, row: np.ndarray) -> None:
        if done.is_set():
            return
        for e in expand(monitor.push(cycle, row)):
            emit(e)
            if e["event"] in ("cycle", "gap") and max_cycles is not None and monitor.cycles >= max_cycles:
                done.set()

    ids = [node_map.cycle] + [nid for _, nid in node_map.signals]
    names = ["cycle"] + [s for s, _ in node_map.signals]
    first = True
    while not done.is_set():
        if deadline is not None and loop.time() >= deadline:
            break
        # asyncua's own watchdog probes the server every watchdog_intervall seconds and, when one
        # probe takes longer than that (1 s by default), drops the connection itself: on a busy
        # machine that tore down healthy connections (the monitor saw "client is disconnected").
        # The health check below decides; asyncua's probe waits as long as all its misses together.
        client = Client(url, timeout=timeout_s, watchdog_intervall=timeout_s * misses)
        assembler = RowAssembler(len(node_map.signals), on_row)
        try:
            await client.connect()
        except (TimeoutError, OSError, ua.UaError) as exc:
            if first:
                raise DataError(f"cannot connect to {url}: {exc or type(exc).__name__}") from None
            await asyncio.sleep(reconnect_s)
            continue
        try:
            try:
                nodes = [client.get_node(i) for i in ids]
            except (ValueError, ua.UaError) as exc:
                raise DataError(f"bad OPC UA node id in the node map: {exc}") from None
            await _check_nodes(client, nodes, names, url)
            index = {n.nodeid.to_string(): i for i, n in enumerate(nodes)}
            sub = await client.create_subscription(publish_ms, _Handler(index, assembler))
            # the trigger must include the source timestamp: a signal that holds its value (a joint
            # at standstill, a quantised reading) still writes every sample, and with the default
            # trigger (status or value changed) those rows would never complete
            trigger = ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp)
            await sub._subscribe(nodes, mfilter=trigger, queuesize=queue, sampling_interval=0.0)  # type: ignore[call-overload]
            if not first:
                counters["reconnects"] += 1
                emit({"event": "reconnected", "url": url, "reconnects": counters["reconnects"]})
            first = False
            missed = 0
            while not done.is_set():
                if deadline is not None and loop.time() >= deadline:
                    done.set()
                    break
                await asyncio.sleep(check_s)
                try:
                    await asyncio.wait_for(client.nodes.server_state.read_value(), timeout=timeout_s)
                    missed = 0
                except (OSError, ConnectionError, TimeoutError, ua.UaError):
                    missed += 1
                    if missed >= misses:
                        raise
        except DataError:
            raise
        except (TimeoutError, OSError, ConnectionError, ua.UaError) as exc:
            if first:
                raise DataError(f"lost {url} while subscribing: {exc or type(exc).__name__}") from None
            assembler.drop()
            gap = monitor.abandon("connection lost")
            if gap is not None:
                emit(gap)
            emit({"event": "disconnected", "url": url, "reason": str(exc) or type(exc).__name__})
            await asyncio.sleep(reconnect_s)
        finally:
            counters["late"] += assembler.late
            if done.is_set():
                assembler.flush()
            try:
                await asyncio.wait_for(client.disconnect(), timeout=timeout_s)
            except Exception:  # noqa: BLE001 - the connection is gone either way
                pass
    return counters

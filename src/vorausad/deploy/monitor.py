"""The cell monitor: rows in, cycles out, alarms as JSON lines.

``CycleMonitor`` takes raw rows (one value per model signal, in physical units) tagged with a
cycle id, and does what the offline pipeline does to a file, one row at a time: it keeps every
``divider``-th row of each cycle counted from the cycle's start (the model's frequency divider),
standardises with the model's scaler, scores online (``deploy.streaming``, 1-NN and MVT-Flow)
against the per-elapsed-time threshold (``deploy.online``), and at the end of each cycle (the
cycle id changes, or the stream ends) decides on the whole cycle. Detectors without a streaming
score (PCA, CAE, ...) are scored once per cycle, at its end, against the whole-cycle threshold.

Events (``dict``, written by the CLI as one JSON line each)::

    {"event": "alarm", "cycle": 17, "time": 3.41, "step": 341, "score": ..., "threshold": ...,
     "top_signals": [{"signal": "motor_iq_3", "contribution": ...}, ...]}
    {"event": "cycle", "cycle": 17, "rows": 1093, "duration": 10.93, "score": ..., "threshold": ...,
     "alarm": true, "first_alarm": 3.41, "filled": 0, "unreliable": false}
    {"event": "gap", "cycle": 18, "rows": 412, "reason": "connection lost"}

``time`` is seconds since the cycle's first row (rows / model rate); ``threshold`` of an alarm
is the online threshold at that elapsed time, of a cycle the level its final score was held to.

NaN / missing policy: a value that is NaN, infinite or missing (a signal that did not update
for a row of the live stream) is replaced by that signal's last valid value in the same cycle
(sample and hold); at a cycle's first row, where there is none, by the training mean (0 after
standardisation). Each replaced value counts in the cycle's ``filled``; a cycle with more than
``max_filled`` (default 1 %) of its values replaced is marked ``"unreliable": true`` (its scores
are still reported: a sensor that drops out is worth a look, but the alarm may be the gap's).
Rows past the model's training length are scored as the model scores them (1-NN cuts them).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vorausad.data.episodes import Episodes, Scaler
from vorausad.deploy.conformal import Calibration
from vorausad.deploy.online import OnlineThreshold
from vorausad.deploy.streaming import StreamScorer, stream_scorer
from vorausad.errors import ConfigError, DataError
from vorausad.models.base import Detector

Event = dict[str, Any]


@dataclass
class _Cycle:
    cycle: Any
    raw_rows: int = 0
    rows: int = 0
    filled: int = 0
    first_alarm: float | None = None
    last_score: float = math.nan
    buffer: list[np.ndarray] = field(default_factory=list)


class CycleMonitor:
    """Online scoring and alarms of a stream of rows (module docstring).

    Args:
        detector: a fitted detector with ``threshold_`` (calibrated).
        scaler: the model's training scaler (raw -> standardised).
        calibration: the model's ``Calibration`` (its ``online`` part is used where present).
        divider: keep every ``divider``-th row of each cycle (source rate / model rate).
        top_n: signals named per alarm. max_filled: share of replaced values that marks a cycle
            unreliable.
    """

    def __init__(self, detector: Detector, scaler: Scaler, calibration: Calibration, *, divider: int = 1,
                 top_n: int = 3, max_filled: float = 0.01) -> None:
        if scaler.signal_names != detector.signal_names_:
            raise DataError("the model's scaler does not describe its signals")
        self.detector = detector
        self.signal_names = detector.signal_names_
        self.mean = scaler.mean.astype(np.float64)
        self.std = scaler.std.astype(np.float64)
        self.calibration = calibration
        self.divider = int(divider)
        if self.divider < 1:
            raise ConfigError(f"divider must be >= 1, got {divider}")
        self.top_n, self.max_filled = int(top_n), float(max_filled)
        self.hz = float(detector.hz_)
        self.scorer: StreamScorer | None = None
        self.online: OnlineThreshold | None = None
        if calibration.online is not None:
            self.scorer = stream_scorer(detector)
            self.online = OnlineThreshold.from_json(calibration.online)
        self.current: _Cycle | None = None
        self._skip: Any = None  # a cycle abandoned after a gap: its later rows are ignored
        self._last = np.zeros(len(self.signal_names))
        self.cycles = 0
        self.alarms = 0

    # -- rows -----------------------------------------------------------------------------------
    def push(self, cycle: Any, values: np.ndarray) -> list[Event]:
        """One raw row (S,) float64 (NaN = missing) of cycle ``cycle``; the events it causes."""
        events: list[Event] = []
        if self._skip is not None and cycle == self._skip:
            return events
        self._skip = None
        if self.current is None or cycle != self.current.cycle:
            if self.current is not None:
                events.append(self.end_cycle())
            self._start(cycle)
        cur = self.current
        assert cur is not None
        cur.raw_rows += 1
        if (cur.raw_rows - 1) % self.divider:
            return events
        row = np.asarray(values, dtype=np.float64)
        bad = ~np.isfinite(row)
        if bad.any():
            cur.filled += int(bad.sum())
            row = np.where(bad, self._last, row)
        self._last = row
        z = ((row - self.mean) / self.std).astype(np.float32)
        cur.rows += 1
        if self.scorer is None:
            cur.buffer.append(z)
            return events
        score = self.scorer.push(z)
        cur.last_score = score
        assert self.online is not None
        level = self.online.threshold_at(cur.rows - 1)
        if cur.first_alarm is None and math.isfinite(score) and math.isfinite(level) and score > level:
            cur.first_alarm = cur.rows / self.hz
            events.append(self._alarm(cur, score, level, cur.rows))
        return events

    def _start(self, cycle: Any) -> None:
        self.current = _Cycle(cycle)
        self._last = self.mean.copy()  # the training mean until the cycle has a valid value
        if self.scorer is not None:
            self.scorer.reset()

    def _alarm(self, cur: _Cycle, score: float, level: float, step: int) -> Event:
        self.alarms += 1
        top = self.scorer.top_signals(self.top_n) if self.scorer is not None else []
        return {
            "event": "alarm", "cycle": cur.cycle, "time": round(step / self.hz, 4), "step": int(step),
            "score": float(score), "threshold": float(level),
            "top_signals": [{"signal": self.signal_names[i], "contribution": float(v)} for i, v in top],
        }

    def end_cycle(self) -> Event:
        """Close the current cycle: its whole-cycle score and verdict (and an end-of-cycle alarm)."""
        cur = self.current
        if cur is None:
            raise RuntimeError("no cycle in progress")
        self.current = None
        self.cycles += 1
        if cur.rows == 0:
            return {"event": "gap", "cycle": cur.cycle, "rows": 0, "reason": "no rows"}
        if self.scorer is not None:
            assert self.online is not None
            final = self.scorer.finish()
            alarm = cur.first_alarm is not None or self.online.alarm_at_end(final, cur.rows)
            level = float(self.online.end_level(np.array([cur.rows]))[0])
        else:
            final = float(self._score_buffer(cur)[0])
            level = self.calibration.threshold
            alarm = final > level
        if alarm and cur.first_alarm is None:
            cur.first_alarm = cur.rows / self.hz
            end_alarm = self._alarm(cur, final, level, cur.rows)
        else:
            end_alarm = None
        event: Event = {
            "event": "cycle", "cycle": cur.cycle, "rows": cur.rows, "duration": round(cur.rows / self.hz, 4),
            "score": float(final), "threshold": float(level), "alarm": bool(alarm), "first_alarm": cur.first_alarm,
            "filled": cur.filled, "unreliable": cur.filled > self.max_filled * cur.rows * len(self.signal_names),
        }
        if end_alarm is not None:
            event["end_alarm"] = end_alarm
        return event

    def abandon(self, reason: str) -> Event | None:
        """Drop the cycle in progress (its rows are incomplete, e.g. after a lost connection)."""
        cur = self.current
        if cur is None:
            return None
        self.current = None
        self._skip = cur.cycle
        return {"event": "gap", "cycle": cur.cycle, "rows": cur.rows, "reason": reason}

    def _score_buffer(self, cur: _Cycle) -> np.ndarray:
        x = np.stack(cur.buffer)[None].astype(np.float32)
        n = x.shape[1]
        ep = Episodes(x=x, mask=np.ones((1, n), bool), anomaly=np.zeros(1, bool), category=np.zeros(1, np.int64),
                      variant=np.full(1, -1, np.int64), sample_id=np.zeros(1, np.int64), signal_names=self.signal_names, hz=self.hz)
        return np.asarray(self.detector.score(ep), dtype=np.float64)


def expand(events: list[Event]) -> list[Event]:
    """Events in output order: a cycle's end-of-cycle alarm line before its cycle line."""
    out: list[Event] = []
    for e in events:
        end = e.pop("end_alarm", None)
        if end is not None:
            out.append(end)
        out.append(e)
    return out


# -- replay ---------------------------------------------------------------------------------------
def _time_seconds(column: Any) -> np.ndarray:
    import pyarrow as pa

    if pa.types.is_timestamp(column.type):
        return column.cast(pa.int64()).to_numpy(zero_copy_only=False) / {"s": 1, "ms": 1e3, "us": 1e6, "ns": 1e9}[column.type.unit]
    return np.asarray(column.to_numpy(zero_copy_only=False), dtype=np.float64)


def replay_rows(path: str, signals: tuple[str, ...], *, batch_rows: int = 65536) -> tuple[float, Iterator[tuple[Any, float, np.ndarray]]]:
    """(file rate in Hz, iterator of (cycle id, time s, raw row (S,))) of a parquet file in the
    official or the generic layout (``sample``, ``time`` and the signal columns)."""
    from vorausad.data.files import open_parquet

    pf = open_parquet(path)
    names = set(pf.schema_arrow.names)
    missing = [c for c in ("sample", "time") if c not in names]
    if missing:
        raise DataError(f"{path} lacks the column(s) {', '.join(missing)} a replay needs")
    absent = [s for s in signals if s not in names]
    if absent:
        more = f" and {len(absent) - 4} more" if len(absent) > 4 else ""
        raise DataError(f"{path} lacks {len(absent)} of the model's signals: {', '.join(absent[:4])}{more}")
    head = pf.read_row_group(0, columns=["sample", "time"]) if pf.num_row_groups else None
    hz = _estimate_hz(head)
    columns = ["sample", "time", *signals]

    def rows() -> Iterator[tuple[Any, float, np.ndarray]]:
        for batch in pf.iter_batches(batch_size=batch_rows, columns=columns):
            sample = batch.column(0).to_numpy(zero_copy_only=False)
            t = _time_seconds(batch.column(1))
            values = np.column_stack([np.asarray(batch.column(i + 2).to_numpy(zero_copy_only=False), dtype=np.float64)
                                      for i in range(len(signals))])
            for i in range(len(sample)):
                yield sample[i].item() if hasattr(sample[i], "item") else sample[i], float(t[i]), values[i]

    return hz, rows()


def _estimate_hz(head: Any) -> float:
    if head is None or head.num_rows < 2:
        raise DataError("the replay file has fewer than 2 rows")
    sample = head.column(0).to_numpy(zero_copy_only=False)
    t = _time_seconds(head.column(1))
    same = sample[1:] == sample[:-1]
    dt = np.diff(t)[same]
    dt = dt[np.isfinite(dt) & (dt > 0)]
    if dt.size == 0:
        raise DataError("cannot tell the replay file's sample rate from its time column")
    return float(1.0 / np.median(dt))


def divider_for(source_hz: float, model_hz: float) -> int:
    """The integer frequency divider from a source rate to the model's; ``DataError`` if none fits."""
    ratio = source_hz / model_hz
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 0.05 * k:
        raise DataError(f"the data's rate ({source_hz:.4g} Hz) is not an integer multiple of the model's ({model_hz:g} Hz)")
    return k


def replay(monitor: CycleMonitor, rows: Iterator[tuple[Any, float, np.ndarray]], emit: Callable[[Event], None], *,
           hz: float, speed: float = 1.0, max_cycles: int | None = None, clock: Callable[[], float] = time.monotonic,
           sleep: Callable[[float], None] = time.sleep) -> None:
    """Feed ``rows`` to ``monitor`` at ``speed`` x the file's rate ``hz`` (0 = as fast as possible),
    until the file ends or ``max_cycles`` cycles have ended.

    Row ``i`` is due ``i / (hz * speed)`` seconds after the first (the time column restarts in
    every cycle of the official layout, so the pace follows the row count).
    """
    start = clock()
    for i, (cycle, _t, values) in enumerate(rows):
        if speed > 0:
            wait = start + i / (hz * speed) - clock()
            if wait > 0:
                sleep(wait)
        for e in expand(monitor.push(cycle, values)):
            emit(e)
        if max_cycles is not None and monitor.cycles >= max_cycles:
            monitor.abandon("stopped")  # the next cycle's first row, which ended the last one
            return
    if monitor.current is not None:
        for e in expand([monitor.end_cycle()]):
            emit(e)

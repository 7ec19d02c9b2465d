"""Deployment in the cell: calibrated alarms, online scoring, drift recalibration, the monitor.

- ``conformal``: split-conformal thresholds at a chosen false-alarm rate, ``calibration.json``;
- ``streaming``: row-by-row scores of 1-NN (causal) and MVT-Flow (bounded look-ahead);
- ``online``: a threshold per elapsed time keeping the whole-cycle false-alarm rate at alpha,
  time to detect against ground-truth onsets;
- ``calibrate``: the two together for one model; ``drift``: recalibration for a new session;
- ``monitor``: rows from a replayed file or an OPC UA server -> cycles -> alarms (JSON lines).

Depends on ``models`` and ``data``; nothing below imports it.
"""

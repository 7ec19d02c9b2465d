"""vorausad: anomaly detection on industrial robot machine data (voraus-AD, MVT-Flow, baselines)."""

__version__ = "0.1.0"

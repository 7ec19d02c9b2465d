"""Data layer: loaders for the official voraus-AD files and for generic long tables."""

from vorausad.data.episodes import Dataset, Episodes, Scaler
from vorausad.data.generic import load_episodes
from vorausad.data.signals import resolve_signals
from vorausad.data.voraus import load_voraus

__all__ = ["Dataset", "Episodes", "Scaler", "load_episodes", "load_voraus", "resolve_signals"]

"""LSTM-VAE baseline (Park et al. 2018): network in ``network``, detector in ``detector``."""

from vorausad.models.lstm_vae.detector import LSTMVAEDetector
from vorausad.models.lstm_vae.network import LSTMVAE

__all__ = ["LSTMVAE", "LSTMVAEDetector"]

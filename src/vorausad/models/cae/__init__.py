"""Convolutional autoencoder baseline (CAE): network in ``network``, detector in ``detector``."""

from vorausad.models.cae.detector import CAEDetector
from vorausad.models.cae.network import ConvAutoencoder

__all__ = ["CAEDetector", "ConvAutoencoder"]

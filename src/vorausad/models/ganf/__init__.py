"""GANF (Dai & Chen, ICLR 2022): graph-augmented normalizing flow baseline."""

from vorausad.models.ganf.detector import GANFDetector
from vorausad.models.ganf.network import ConditionalMADE, ConditionalMAF, GANFNet, acyclicity

__all__ = ["GANFDetector", "GANFNet", "ConditionalMAF", "ConditionalMADE", "acyclicity"]

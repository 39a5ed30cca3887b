"""Networks: the action CVAE, the discriminator and SAC actor/critic factories."""

from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.modules.discriminator import Discriminator

__all__ = ["ActionCVAE", "Discriminator"]

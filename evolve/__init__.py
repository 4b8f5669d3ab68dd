"""evolve: neuroevolution of neural-network policies for Gymnasium environments."""

__version__ = "0.1.0"

"""Hydra config groups of psmkit, shipped as package data (``pkg://psmkit_conf``)."""

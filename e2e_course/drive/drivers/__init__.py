"""Drivers: scripted expert, constant baseline; the model driver and gamepad driver live beside them."""
from .base import ConstantDriver, Driver, DriverOutput

__all__ = ["ConstantDriver", "Driver", "DriverOutput"]

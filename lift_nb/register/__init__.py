"""Coarse registration of two coloured point sets (Gaussian centres + ambient colour, or raw clouds)."""

from .coarse import RegistrationConfig, RegistrationResult, register_point_clouds

__all__ = ["RegistrationConfig", "RegistrationResult", "register_point_clouds"]

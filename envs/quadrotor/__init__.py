"""Quadrotor transfer of DroneSupplier (see README.md)."""

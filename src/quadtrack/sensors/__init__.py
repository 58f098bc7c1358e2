"""Sensors: GPS, barometer, INS (and GPS velocity, gyro) with rate, noise, bias, latency, faults."""

from quadtrack.sensors.model import FaultSpec, SensorSettings, SensorSpec

__all__ = ["FaultSpec", "SensorSettings", "SensorSpec"]

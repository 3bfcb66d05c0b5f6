"""accelerometer: true signal + bias + std w, one standard normal per runner step (paper-notes,
sensors item: 0.05 m/s^2 per 1 kHz sample). The checks are shared with the other sensor: see sensor_contract.py."""

from tests.blocks.sensor_contract import SensorContract


class TestAccelerometer(SensorContract):
    TYPE, IN, STD = "accelerometer", "a", 0.05

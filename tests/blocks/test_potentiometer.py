"""potentiometer: true signal + bias + std w, one standard normal per runner step (paper-notes,
sensors item: 0.5 mm). The checks are shared with the other sensor: see sensor_contract.py."""

from tests.blocks.sensor_contract import SensorContract


class TestPotentiometer(SensorContract):
    TYPE, IN, STD = "potentiometer", "d", 0.5e-3

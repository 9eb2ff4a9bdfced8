"""FMI 3.0 FMU: the constant-gain LQR controller (drop-in for SDREController). Ports and behaviour: models.components.LQRControllerComponent."""

from fmus.slave3 import ComponentSlave3, Fmi3Slave
from models.components import LQRControllerComponent


class LQRControllerFmi3(ComponentSlave3, Fmi3Slave):  # Fmi3Slave named: pythonfmu3 finds the FMU class by it
    component = LQRControllerComponent

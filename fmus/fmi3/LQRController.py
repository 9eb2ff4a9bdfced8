"""FMI 3.0 FMU: the constant-gain LQR controller (drop-in for SDREController). Ports and behaviour: models.components.LQRControllerComponent."""

from fmus.slave import ComponentSlave3
from models.components import LQRControllerComponent


class LQRController(ComponentSlave3):
    component = LQRControllerComponent

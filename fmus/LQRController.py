"""FMU: a constant-gain LQR controller, drop-in for SDREController. Ports and behaviour: models.components.LQRControllerComponent."""

from fmus.slave import ComponentSlave
from models.components import LQRControllerComponent


class LQRController(ComponentSlave):
    component = LQRControllerComponent

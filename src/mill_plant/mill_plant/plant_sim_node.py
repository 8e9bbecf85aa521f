"""`plant_sim` node: the simulated machine (identified models, disturbances, encoders).

It samples the simulator through the same `PlantIO` as the hardware driver uses, with the
simulator backend enabled from the start. See `plant_io` for lockstep and real time.
"""

from __future__ import annotations

from rclpy.node import Node

from mill_plant.backends import SimBackend
from mill_plant.plant_io import PlantIO, declare_plant_params
from mill_ros.spin import main_for


class PlantSimNode(Node):
    def __init__(self, name: str = "plant_sim", **kw) -> None:
        super().__init__(name, **kw)
        cfg = declare_plant_params(self)
        backend = SimBackend(cfg.make_sim())
        backend.open()
        backend.enable_amplifiers()  # enable first: the axis is held while the brake lets go
        backend.release_brake()
        self.io = PlantIO(self, cfg, backend)
        self.io.start()
        self.get_logger().info(f"{cfg.describe()}, backend sim")

    def on_shutdown(self) -> None:
        self.io.shutdown()


def main() -> int:
    return main_for(PlantSimNode, "plant_sim")

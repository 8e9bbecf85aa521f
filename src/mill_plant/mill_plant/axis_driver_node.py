"""`axis_driver` lifecycle node: the machine behind a backend (hardware, or the simulator).

Transitions (ros2 lifecycle, managed through the standard lifecycle services):
- configure: read parameters, create and `open()` the backend (fail-safe: amplifiers off,
  brake on), create the topics;
- activate: release the brake, enable the amplifiers, start sampling (commands reach the
  hardware only from here on);
- deactivate: stop sampling, disable the amplifiers, engage the brake;
- cleanup / shutdown: close the backend.

Parameter `backend` selects the backend from `mill_plant.backends.BACKENDS` (`sim` here;
see the README for writing one for a real machine). With `autostart` (default true) the
node configures and activates itself at start, as the graph runner expects.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from mill_plant.backends import BACKENDS, make_backend
from mill_plant.plant_io import PlantIO, declare_plant_params
from mill_plant.safety import safe_state
from mill_ros.params import Params
from mill_ros.spin import main_for


class AxisDriverNode(LifecycleNode):
    def __init__(self, name: str = "axis_driver", **kw) -> None:
        super().__init__(name, **kw)
        p = Params(self)
        self.backend_name = p.string("backend", "sim", "hardware backend",
                                     tuple(sorted(BACKENDS)))
        self.autostart = p.boolean("autostart", True, "configure and activate at start")
        self.udp = {
            "address": p.string("address", "127.0.0.1:47800",
                                "udp backend: the DAQ's address, host:port"),
            "timeout_s": p.number("udp_timeout_s", 0.2, "udp backend: reply timeout of one "
                                  "exchange (s)", positive=True),
            "attempts": p.integer("udp_attempts", 3, "udp backend: tries per exchange", lo=1),
            "heartbeat_period_s": p.number("heartbeat_period_s", 0.02,
                                           "udp backend: heartbeat period (s)", positive=True),
            "heartbeat_timeout_s": p.number("heartbeat_timeout_s", 0.5, "udp backend: no DAQ "
                                            "heartbeat this long is a fault (s)", positive=True),
            "loss_rate": p.number("udp_loss_rate", 0.0, "udp backend, tests only: drop this "
                                  "share of the datagrams sent", lo=0.0, hi=0.99),
        }
        self.cfg = declare_plant_params(self)
        self.io: PlantIO | None = None
        if self.autostart:
            self.trigger_configure()
            self.trigger_activate()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        kwargs = {"sim": self.cfg.make_sim()} if self.backend_name == "sim" else self.udp
        backend = make_backend(self.backend_name, **kwargs)
        backend.open()
        self.io = PlantIO(self, self.cfg, backend)
        self.get_logger().info(f"configured with backend '{self.backend_name}'")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self.io is not None
        result = super().on_activate(state)  # activates the lifecycle publishers first
        self.io.backend.enable_amplifiers()  # first: the axis is held when the brake lets go
        self.io.backend.release_brake()
        self.io.start()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.io is not None:
            self.io.stop()
            safe_state(self.io.backend)
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.io is not None:
            self.io.backend.close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState | None = None) -> TransitionCallbackReturn:
        if self.io is not None:
            self.io.stop()
            self.io.backend.close()
            self.io.write_summary()
            self.io = None
        return TransitionCallbackReturn.SUCCESS


def main() -> int:
    return main_for(AxisDriverNode, "axis_driver")

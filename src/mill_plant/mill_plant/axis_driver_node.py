"""`axis_driver` lifecycle node: the machine behind a backend (hardware, or the simulator).

Transitions (ros2 lifecycle, managed through the standard lifecycle services, e.g.
`ros2 lifecycle set /axis_driver configure`):
- configure: read parameters, create and `open()` the backend (fail-safe: amplifiers off,
  brake on), create the topics; a backend that cannot be opened fails the transition
  (on_error: safe state, everything released, back to unconfigured);
- activate: enable the amplifiers, then release the brake (the axis is under servo control
  before the brake lets go), start sampling (commands reach the hardware only from here on);
  a backend that fails them fails the transition (on_error, as configure's); with
  `autostart` a failed configure or activate ends the node with one `axis_driver: error:`
  line (status 2) and no log line of its own;
- deactivate: stop sampling, disable the amplifiers, engage the brake;
- cleanup: close the backend and release the topics (a new configure makes new ones);
- shutdown (and SIGINT), on_error: stop, safe state, close the backend.
A transition that is not valid from the current state is answered `success=False`.

Parameters: `mill_plant.node_params.AXIS_DRIVER`. `backend` selects the backend from
`mill_plant.backends.BACKENDS` (`sim`, `udp`; see the user guide for writing one for a real
machine). `autostart` (default false) makes the
node configure and activate itself at start; `millctl run` sets it (the runner drives the
transitions); a lifecycle manager leaves it false.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from mill_plant.backends import BackendError, make_backend
from mill_plant.daq_emulator import parse_address
from mill_plant.node_params import DRIVER, backend_kwargs
from mill_plant.plant_io import PlantIO, declare_plant_params
from mill_plant.safety import safe_state
from mill_ros.lifecycle import refuse_invalid_transitions
from mill_ros.params import ParameterError, declare
from mill_ros.spin import main_for


class AxisDriverNode(LifecycleNode):
    def __init__(self, name: str = "axis_driver", **kw) -> None:
        super().__init__(name, **kw)
        v = declare(self, DRIVER)
        self.backend_name, self.autostart = v["backend"], v["autostart"]
        try:  # the address's form is checked as given (its host is resolved at configure)
            parse_address(v["address"])
        except ValueError as exc:
            raise ParameterError(f"parameter address: {exc}") from None
        self.udp = backend_kwargs(v)
        self.cfg = declare_plant_params(self)
        self.io: PlantIO | None = None
        self._why = ""  # why the last configure or activate failed
        refuse_invalid_transitions(self)
        if self.autostart:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(f"configure failed: {self._why}")
            if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(f"activate failed: {self._why}")  # exit 2, one line
        # last: a node that fails to start says only its one error line
        self.get_logger().info(f"{self.cfg.describe()}, backend {self.backend_name}"
                               + (f" at {v['address']}" if self.backend_name == "udp" else "")
                               + (", autostart" if self.autostart else
                                  ", waiting for a lifecycle manager (autostart false)"))

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        kwargs = {"sim": self.cfg.make_sim()} if self.backend_name == "sim" else self.udp
        try:
            backend = make_backend(self.backend_name, **kwargs)
            backend.open()
        except (BackendError, OSError, ValueError, RuntimeError) as exc:
            at = f" (address {self.udp['address']})" if self.backend_name == "udp" else ""
            self._why = f"backend '{self.backend_name}' did not open{at}: {exc}"
            self._log_error(self._why)
            return TransitionCallbackReturn.ERROR  # on_error follows
        self.io = PlantIO(self, self.cfg, backend)
        self.get_logger().info(f"configured (unconfigured -> inactive): backend "
                               f"'{self.backend_name}' open, amplifiers disabled, brake engaged")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self.io is not None
        result = super().on_activate(state)  # activates the lifecycle publishers first
        try:
            self.io.backend.enable_amplifiers()  # first: the axis is held when the brake lets go
            self.io.backend.release_brake()
        except BackendError as exc:  # on_error follows: safe state, backend closed
            self._why = f"backend '{self.backend_name}' did not activate: {exc}"
            self._log_error(self._why)
            return TransitionCallbackReturn.ERROR
        self.io.start()
        self.get_logger().info("activated (inactive -> active): amplifiers enabled, brake "
                               "released, sampling")
        return result

    def _log_error(self, text: str) -> None:
        """A failed transition's log line; with autostart none (the node ends with the one
        `axis_driver: error:` line saying it)."""
        if not self.autostart:
            self.get_logger().error(text)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.io is not None:
            self.io.stop()
            safe_state(self.io.backend)
        self.get_logger().info("deactivated (active -> inactive): sampling stopped, amplifiers "
                               "disabled, brake engaged")
        return super().on_deactivate(state)

    def _release(self, summary: bool) -> None:
        """Stop sampling, safe state, close the backend, release the topics."""
        if self.io is None:
            return
        io, self.io = self.io, None
        io.shutdown(summary)
        io.close()

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release(summary=False)
        self.get_logger().info("cleaned up (inactive -> unconfigured): backend closed, topics "
                               "released")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState | None = None) -> TransitionCallbackReturn:
        had_backend = self.io is not None
        self._release(summary=True)
        self.get_logger().info("shut down: " + ("safe state, backend closed" if had_backend
                                                else "no backend open"))
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition failed: the machine safe, everything released, back to unconfigured."""
        self._log_error(f"transition from '{state.label}' failed: safe state, backend closed")
        self._release(summary=not self.autostart)
        return TransitionCallbackReturn.SUCCESS


def main() -> int:
    return main_for(AxisDriverNode, "axis_driver")

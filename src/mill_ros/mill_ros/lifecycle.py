"""Lifecycle glue: a transition request that is not valid from the current state is answered
`success=False` (rclpy's own service lets the error escape and ends the process)."""

from __future__ import annotations

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode

__all__ = ["refuse_invalid_transitions"]


def refuse_invalid_transitions(node: LifecycleNode) -> None:
    """Wrap the node's change_state service so an invalid transition fails politely."""
    service = node._service_change_state
    inner = service.callback

    def guarded(request, response):
        try:
            return inner(request, response)
        except _rclpy.RCLError as exc:
            state = node._state_machine.current_state[1]
            node.get_logger().warning(
                f"transition {transition_name(request.transition.id, request.transition.label)}"
                f" refused: not valid from state '{state}' ({str(exc).split(',')[0]})")
            response.success = False
            return response

    service.callback = guarded


def transition_name(transition_id: int, label: str = "") -> str:
    """A lifecycle transition by name (`configure`, ...), from its label or, for a request
    that gives only the id, from lifecycle_msgs' constants."""
    if label:
        return f"'{label}'"
    from lifecycle_msgs.msg import Transition

    for attr in dir(Transition):
        if attr.startswith("TRANSITION_") and getattr(Transition, attr) == transition_id:
            return f"'{attr.removeprefix('TRANSITION_').lower()}' ({transition_id})"
    return f"{transition_id} (unknown)"

"""What the catalogue cranes share: gravity and the cable conditions."""

from __future__ import annotations

from ..problems import Condition

GRAVITY = 9.81

#: What to see in the animation of a crane with a trolley (report caption).
TROLLEY_ANIMATION = "watch the load swing relative to the trolley and come to rest at the target."


def cable_conditions(l, lam) -> list[Condition]:
    """The rope must stay longer than zero and the cable must pull
    (``lambda * l > 0``), with what to do when it would not."""
    return [
        Condition(l, "rope length l", "keep the load below the suspension point"),
        Condition(
            lam * l,
            "cable force lambda*l",
            "the cable would have to push: lower the load more slowly (g + z''_d must stay positive) or lengthen the maneuver",
        ),
    ]

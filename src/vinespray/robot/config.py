"""Settings of the robot model: the sprayer on the tool flange and the arm's mount on the vehicle.

Frames: the *flange* frame is Kinova's tool frame (z out of the bracelet). The *vehicle* frame has
its origin on the ground under the vehicle's centre, x along the row, z up; it moves along world x
only. The *arm-base* frame is Kinova's base frame, mounted on the vehicle without rotation at
``mount_offset``, so ``p_world = p_arm + (base_x, 0, 0) + mount_offset``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from vinespray.schema import require


def _finite(values: tuple[float, ...]) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass(frozen=True, kw_only=True)
class SprayerConfig:
    """The spray stick on the tool flange and the spray frame ahead of the nozzle.

    From the flange origin a straight stick reaches ``stick_offset``; there the nozzle is turned by
    ``stick_angle_deg`` about the flange x axis, and its z axis is the spray direction. The spray
    frame lies ``spray_distance`` ahead of the nozzle along that axis. With the defaults the spray
    frame is at (0, 0.251, 0.7831) m in the flange frame, spraying along (0, 0.5, 0.866).
    """

    stick_offset: tuple[float, float, float] = (0.0, 0.076, 0.48)  # [m] nozzle in the flange frame
    stick_angle_deg: float = -30.0  # [deg] nozzle rotation about the flange x axis
    spray_distance: float = 0.35  # [m] nozzle -> spray frame along the spray direction

    def __post_init__(self) -> None:
        require(
            _finite(self.stick_offset) and math.hypot(*self.stick_offset) <= 1.5,
            "sprayer.stick_offset",
            self.stick_offset,
            "expected finite values within 1.5 m of the flange",
        )
        require(
            math.isfinite(self.stick_angle_deg) and -180.0 <= self.stick_angle_deg <= 180.0,
            "sprayer.stick_angle_deg",
            self.stick_angle_deg,
            "expected a finite angle in [-180, 180] deg",
        )
        require(
            math.isfinite(self.spray_distance) and 0.0 < self.spray_distance <= 2.0,
            "sprayer.spray_distance",
            self.spray_distance,
            "expected a distance in (0, 2] m",
        )


@dataclass(frozen=True, kw_only=True)
class RobotConfig:
    """The mobile manipulator: sprayer, arm mount on the vehicle and the canopy plane.

    ``canopy_y`` is the world y of the canopy plane, i.e. its distance from the vehicle's centre
    line (the vehicle drives along world y = 0). The default puts the plane through the spray frame
    of the preferred pose ``q_d`` (0.858 m from the arm base with the default sprayer and mount).
    """

    sprayer: SprayerConfig = field(default_factory=SprayerConfig)
    mount_offset: tuple[float, float, float] = (0.0, 0.0, 0.45)  # [m] arm base, vehicle frame
    canopy_y: float = 0.858  # [m] world y of the canopy plane (spray frame at q_d)

    def __post_init__(self) -> None:
        from vinespray.robot.model import template_limits  # (the hull is in the MJCF)

        hull = template_limits()
        (half_x, half_y), top = hull.hull_half, hull.hull_top_z
        mx, my, mz = self.mount_offset
        require(
            _finite(self.mount_offset)
            and abs(mx) <= half_x
            and abs(my) <= half_y
            and top <= mz <= 1.5,
            "mount_offset",
            self.mount_offset,
            f"expected |x| <= {half_x:g}, |y| <= {half_y:g} and {top:g} <= z <= 1.5 m "
            "(on the vehicle hull)",
        )
        require(
            math.isfinite(self.canopy_y) and 0.3 <= self.canopy_y - my <= 2.0,
            "canopy_y",
            self.canopy_y,
            "expected the canopy plane 0.3 to 2 m beside the arm base (+y side)",
        )

    @property
    def canopy_y_arm(self) -> float:
        """[m] y of the canopy plane in the arm-base frame."""
        return self.canopy_y - self.mount_offset[1]

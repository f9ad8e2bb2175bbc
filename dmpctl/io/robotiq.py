"""The Robotiq FT300 ROS 1 driver's custom message, so bags that carry it can be read and written.

The ROS 1 node ``rq_sensor`` (package ``robotiq_ft_sensor``) publishes two topics (docs/design/learning-chain.md):

- ``robotiq_ft_sensor``: ``robotiq_ft_sensor/ft_sensor`` — six float32 (Fx Fy Fz Mx My Mz), **no header**,
  so the only time a bag has for it is the receive (log) time;
- ``robotiq_ft_wrench``: ``geometry_msgs/WrenchStamped`` with frame id ``robotiq_ft_frame_id``.

Both are in the sensor frame (tool0 rotated +90° about z, 41.5 mm along z: ``dmpctl.scenario.FT_*``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # rosbags only where a typestore is built (io/bags.py imports this module's constants)
    from rosbags.typesys.store import Typestore

#: rosbags' normalised type name (a ROS 1 bag stores it as ``robotiq_ft_sensor/ft_sensor``).
FT_SENSOR_TYPE = "robotiq_ft_sensor/msg/ft_sensor"

#: The message definition (``robotiq_ft_sensor/msg/ft_sensor.msg``).
FT_SENSOR_MSG = "float32 Fx\nfloat32 Fy\nfloat32 Fz\nfloat32 Mx\nfloat32 My\nfloat32 Mz\n"

#: Frame id the ROS 1 node puts on ``robotiq_ft_wrench``; used for the headerless type as well.
FT_FRAME_ID = "robotiq_ft_frame_id"

#: Topic names of the ROS 1 node (relative names, recorded under the root namespace).
FT_SENSOR_TOPIC = "/robotiq_ft_sensor"
FT_WRENCH_TOPIC = "/robotiq_ft_wrench"


def register_robotiq(typestore: Typestore) -> Typestore:
    """Add ``robotiq_ft_sensor/msg/ft_sensor`` to ``typestore`` (in place) and return it."""
    from rosbags.typesys import get_types_from_msg

    if FT_SENSOR_TYPE not in typestore.fielddefs:
        typestore.register(get_types_from_msg(FT_SENSOR_MSG, FT_SENSOR_TYPE))
    return typestore

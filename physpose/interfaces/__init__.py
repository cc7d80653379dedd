"""ROS 2 message types: the rosbags type store (ROS 2 Jazzy) plus physpose_msgs from msgs/*.msg.

Messages are the rosbags dataclasses; CDR bytes are what a ROS 2 node sends, with the 4-byte
encapsulation header. Large primitive arrays decode as numpy views onto the received buffer.
"""

from physpose.interfaces.convert import (
    array_from_image,
    header,
    human_pose,
    image_from_array,
    ns_from_time,
    time_from_ns,
)
from physpose.interfaces.dicts import message_from_dict, message_to_dict
from physpose.interfaces.typestore import (
    InterfaceError,
    MessageType,
    dds_type_name,
    deserialize,
    msg_class,
    msgdef,
    serialize,
    type_hash,
    type_name,
    type_name_of,
    typestore,
)

__all__ = [
    "InterfaceError",
    "MessageType",
    "array_from_image",
    "dds_type_name",
    "deserialize",
    "header",
    "human_pose",
    "image_from_array",
    "message_from_dict",
    "message_to_dict",
    "msg_class",
    "msgdef",
    "ns_from_time",
    "serialize",
    "time_from_ns",
    "type_hash",
    "type_name",
    "type_name_of",
    "typestore",
]

"""ROS 2 message types: the rosbags type store (ROS 2 Jazzy) plus physpose_msgs from msgs/*.msg.

Messages are the rosbags dataclasses; CDR bytes are what a ROS 2 node sends, with the 4-byte
encapsulation header. Large primitive arrays decode as numpy views onto the received buffer.
"""

from physpose.interfaces.bodies import HUMANOID_BODIES
from physpose.interfaces.cdr import deserialize, serialize, serialize_into, serialized_size
from physpose.interfaces.convert import header, human_pose, human_poses, ns_from_time, time_from_ns
from physpose.interfaces.dicts import message_from_dict, message_to_dict
from physpose.interfaces.images import (
    ENCODINGS,
    Encoding,
    array_from_image,
    compress,
    decompress,
    fill_image,
    from_cv,
    image_from_array,
    to_cv,
)
from physpose.interfaces.typestore import (
    InterfaceError,
    MessageType,
    dds_type_name,
    msg_class,
    msgdef,
    type_hash,
    type_name,
    type_name_of,
    typestore,
)

__all__ = [
    "ENCODINGS",
    "HUMANOID_BODIES",
    "Encoding",
    "InterfaceError",
    "MessageType",
    "array_from_image",
    "compress",
    "dds_type_name",
    "decompress",
    "deserialize",
    "fill_image",
    "from_cv",
    "header",
    "human_pose",
    "human_poses",
    "image_from_array",
    "message_from_dict",
    "message_to_dict",
    "msg_class",
    "msgdef",
    "ns_from_time",
    "serialize",
    "serialize_into",
    "serialized_size",
    "time_from_ns",
    "to_cv",
    "type_hash",
    "type_name",
    "type_name_of",
    "typestore",
]

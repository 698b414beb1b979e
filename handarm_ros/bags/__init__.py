"""rosbag2 bags without ROS: write (MCAP with ros2msg schemas, or sqlite3), read
(whole or cut short), inspect. Used by the recorder and player nodes, the
``handarm info/export/plot`` commands and the scenario's bag sink; nothing here
imports rclpy."""
from .errors import BagError, BagExists, CorruptBag, NotABag
from .info import BagInfo, bag_info, format_info
from .metadata import BagMeta, FileMeta, TopicMeta, read_metadata
from .reader import Bag, Record, open_bag
from .types import deserialize, qos_records, serialize, type_info, typestore
from .writer import COMPRESSIONS, STORAGES, BagWriter

__all__ = [
           "COMPRESSIONS",
           "STORAGES",
           "Bag",
           "BagError",
           "BagExists",
           "BagInfo",
           "BagMeta",
           "BagWriter",
           "CorruptBag",
           "FileMeta",
           "NotABag",
           "Record",
           "TopicMeta",
           "bag_info",
           "deserialize",
           "format_info",
           "open_bag",
           "qos_records",
           "read_metadata",
           "serialize",
           "type_info",
           "typestore",
]

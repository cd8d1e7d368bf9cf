"""rosbag2 (Jazzy) MCAP bags: writing (one message at a time, or whole numpy
columns: ``headless_bag.write_headless_bag``), reading (and recovering),
message definitions and type hashes.

No ROS import: the CDR bytes pass through untouched.
"""

from delayed_arm_sim.bag.reader import Bag, BagError, BagMessage, open_bag
from delayed_arm_sim.bag.writer import BagWriteError, BagWriter

#: MCAP metadata record holding the run's parameter YAML: keys ``path``, ``text``.
CONFIG_METADATA = "delayed_arm_sim/config"
#: MCAP metadata record written at close: ``wall_time`` (s, repr of a float),
#: ``counts`` (JSON object topic -> messages recorded) and, from a recorder with
#: a run id, ``refused`` (JSON object topic -> messages refused as not the run's).
RUN_METADATA = "delayed_arm_sim/run"

__all__ = [
    "Bag", "BagError", "BagMessage", "BagWriteError", "BagWriter",
    "CONFIG_METADATA", "RUN_METADATA", "open_bag",
]

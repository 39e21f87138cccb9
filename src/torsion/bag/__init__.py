"""rosbag2-compatible MCAP bags (metadata version 9), ROS-free.

- :class:`BagWriter` (writer.py): write raw CDR into a bag folder; the API is
  in ``torsion.bag.writer``'s docstring. Its MCAP storage backend (the ``mcap``
  library under ``rosbags.rosbag2.Writer``) is storage_mcap.py.
- :func:`read_messages`, :func:`info`, :func:`field_arrays`, :class:`Bag` (reader.py).
- :func:`repair` (repair.py): close the files of a killed recorder, rebuild metadata.yaml.
- :class:`MessageTypes` (msgdefs.py): full definitions and RIHS01 hashes.
- :class:`Recorder`, :class:`Player` (record.py, play.py): the logic of the recorder and player nodes.
"""
from .errors import BagError, BagFormatError, BagMetadataError, BagTruncatedError, BagTypeError, BagWriteError
from .msgdefs import MessageTypes, header_stamp_ns
from .play import Player, PlayEvent
from .reader import Bag, BagMessage, field_arrays, info, open_bag, read_messages
from .record import Recorder
from .repair import repair, scan
from .writer import BagWriter

__all__ = ["BagWriter", "Recorder", "Player", "PlayEvent", "Bag", "BagMessage", "read_messages", "info", "field_arrays",
           "open_bag", "repair", "scan", "MessageTypes",
 "header_stamp_ns", "BagError", "BagFormatError", "BagMetadataError",
           "BagTruncatedError", "BagTypeError", "BagWriteError"]

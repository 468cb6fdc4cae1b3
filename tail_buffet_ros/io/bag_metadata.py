"""``metadata.yaml`` of a rosbag2 bag folder holding one MCAP file.

rosbag2 (Humble and later) opens a bare ``.mcap`` file, but a bag folder needs this index. The
layout is rosbag2's version 5 (the first with the ``files`` list), which later readers accept.
"""

from __future__ import annotations

from pathlib import Path

import yaml


def write_bag_metadata(
    folder: Path,
    mcap_name: str,
    topics: dict[str, tuple[str, str]],
    counts: dict[str, int],
    start_ns: int,
    end_ns: int,
) -> Path:
    """Write ``folder/metadata.yaml``; ``topics``: name -> (type, offered QoS YAML)."""
    duration = max(end_ns - start_ns, 0)
    total = sum(counts.values())
    info = {
        "version": 5,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start_ns},
        "message_count": total,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": name,
                    "type": type_name,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": qos,
                },
                "message_count": counts.get(name, 0),
            }
            for name, (type_name, qos) in topics.items()
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [mcap_name],
        "files": [
            {
                "path": mcap_name,
                "starting_time": {"nanoseconds_since_epoch": start_ns},
                "duration": {"nanoseconds": duration},
                "message_count": total,
            }
        ],
    }
    path = Path(folder) / "metadata.yaml"
    path.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    return path

"""rosbag2 MCAP bags: the writer, the reader, the CDR codec, the manifest, recovery, signals."""

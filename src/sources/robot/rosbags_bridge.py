"""satdata's bridge to the rosbags library, run inside satdata by the embedded interpreter (pyo3).

rosbags reads the containers (ROS1 bag v2.0 with plain, bz2 or lz4 chunks; ROS2 sqlite3 storage files) and
their connection metadata. The raw message bytes go back to Rust, where satdata decodes them: no message is
deserialized here.

A ROS2 .db3 file is opened on its own (rosbags' storage reader), not through the metadata.yaml of its
directory: the database's own topics table is then the authority. rosbags' directory reader matches the
database's connections to those of metadata.yaml including their QoS profiles, and yields nothing when they
differ (as in rosbag2's talker test bag, whose metadata.yaml and database disagree on the QoS deadlines).
"""

from pathlib import Path


def _reader(path, kind):
    if kind == 'ros1':
        from rosbags.rosbag1 import Reader
    else:
        from rosbags.rosbag2 import Reader
    return Reader(Path(path))


def _ros1_compressions(reader):
    from rosbags.rosbag1 import reader as ros1

    names = {fn: name for name, fn in ros1.decompressors.items()}
    return sorted({names.get(c.decompressor, 'unknown') for c in reader.chunks.values()})


def _msgtype(c, kind):
    # rosbags names every type the ROS2 way; a ROS1 bag records `pkg/Name`.
    return c.msgtype.replace('/msg/', '/') if kind == 'ros1' else c.msgtype


def info(path, kind):
    """Connections with counts, message count, time range and chunk compression of one file."""
    with _reader(path, kind) as r:
        connections = []
        for c in r.connections:
            if kind == 'ros1':
                encoding = 'ros1'
            else:
                encoding = c.ext.serialization_format
            connections.append((c.topic, _msgtype(c, kind), encoding, int(c.msgcount)))
        count = int(r.message_count)
        start = int(r.start_time) if count else None
        # rosbags reports the end as one past the last stamp.
        end = int(r.end_time) - 1 if count else None
        compression = _ros1_compressions(r) if kind == 'ros1' else []
        return {
            'connections': connections,
            'messages': count,
            'start': start,
            'end': end,
            'compression': compression,
        }


def read(path, kind, windowed, whole, start, stop):
    """(connections, messages): connections as (topic, type, encoding); messages as (topic, log time ns,
    raw bytes) of the `windowed` topics with start <= time < stop and of the `whole` topics at any time."""
    with _reader(path, kind) as r:
        connections = []
        for c in r.connections:
            encoding = 'ros1' if kind == 'ros1' else c.ext.serialization_format
            connections.append((c.topic, _msgtype(c, kind), encoding))
        out = []
        win = [c for c in r.connections if c.topic in windowed and c.topic not in whole]
        if win:
            for c, t, raw in r.messages(connections=win, start=start, stop=stop):
                out.append((c.topic, t, bytes(raw)))
        full = [c for c in r.connections if c.topic in whole]
        if full:
            for c, t, raw in r.messages(connections=full):
                out.append((c.topic, t, bytes(raw)))
        return connections, out


def write_samples(bag_path, rosbag2_dir, messages):
    """Writes the sample recording as a ROS1 bag (lz4 chunks) and a rosbag2 sqlite3 directory.

    `messages` are (topic, ROS2 type name, log time ns, CDR bytes) in log-time order; the ROS1 bytes are
    rosbags' own conversion of the CDR bytes, and the message definitions come from rosbags' type stores.
    """
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    ros2 = get_typestore(Stores.ROS2_HUMBLE)
    topics = []
    for topic, msgtype, _, _ in messages:
        if (topic, msgtype) not in topics:
            topics.append((topic, msgtype))
    # rosbags' noetic store lacks tf2_msgs: take the fields of such types from the ROS2 store (their
    # nested types, e.g. geometry_msgs/TransformStamped, resolve to the ROS1 definitions, Header with seq).
    missing = {t: ros2.fielddefs[t] for _, t in topics if t not in ros1.fielddefs}
    if missing:
        ros1.register(missing)

    writer = Writer1(Path(bag_path))
    writer.set_compression(Writer1.CompressionFormat.LZ4)
    with writer as w:
        conns = {t: w.add_connection(t, ty, typestore=ros1) for t, ty in topics}
        for topic, msgtype, stamp, raw in messages:
            w.write(conns[topic], stamp, bytes(ros2.cdr_to_ros1(raw, msgtype)))

    with Writer2(Path(rosbag2_dir), version=9) as w:
        conns = {t: w.add_connection(t, ty, typestore=ros2) for t, ty in topics}
        for topic, _, stamp, raw in messages:
            w.write(conns[topic], stamp, raw)


def msgdefs(msgtypes):
    """ROS2 message definitions (ros2msg text, dependencies appended) from rosbags' type store, for MCAP
    schemas."""
    from rosbags.typesys import Stores, get_typestore

    ros2 = get_typestore(Stores.ROS2_HUMBLE)
    return [ros2.generate_msgdef(t, ros_version=2)[0] for t in msgtypes]

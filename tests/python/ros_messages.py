"""Test vectors for satdata's ROS message decoder, serialized by rosbags (an independent implementation).

Prints JSON: a list of {type, cdr_le, cdr_be, ros1 (hex), value (the fields)} for each message type that
satdata decodes. The ROS1 bytes are rosbags' conversion of the little-endian CDR bytes.
"""

import json

import numpy as np
from rosbags.typesys import Stores, get_typestore

ts = get_typestore(Stores.ROS2_HUMBLE)
T = ts.types


def header(sec, nanosec, frame):
    return T['std_msgs/msg/Header'](
        stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame
    )


def tfs(parent, child, sec, t, q):
    return T['geometry_msgs/msg/TransformStamped'](
        header=header(sec, 250, parent),
        child_frame_id=child,
        transform=T['geometry_msgs/msg/Transform'](
            translation=T['geometry_msgs/msg/Vector3'](x=t[0], y=t[1], z=t[2]),
            rotation=T['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def tfs_value(parent, child, sec, t, q):
    return {'frame_id': parent, 'sec': sec, 'nsec': 250, 'child': child, 't': t, 'q': q}


points = np.zeros(3, dtype=[('z', '<f4'), ('i', '<u2'), ('pad', 'V2'), ('x', '<f8'), ('y', '<f8')])
points['x'] = [1.5, -2.0, 0.25]
points['y'] = [0.5, 4.0, -8.0]
points['z'] = [3.0, 0.125, 9.5]
points['i'] = [7, 8, 9]
PF = T['sensor_msgs/msg/PointField']

cases = [
    (
        'sensor_msgs/msg/JointState',
        T['sensor_msgs/msg/JointState'](
            header=header(1700000000, 123456789, 'base'),
            name=['a', 'bb', 'ccc'],
            position=np.array([0.1, -0.2, 3e5]),
            velocity=np.array([], dtype=np.float64),
            effort=np.array([1.5]),
        ),
        {
            'sec': 1700000000,
            'nsec': 123456789,
            'frame_id': 'base',
            'name': ['a', 'bb', 'ccc'],
            'position': [0.1, -0.2, 3e5],
            'velocity': [],
            'effort': [1.5],
        },
    ),
    (
        'sensor_msgs/msg/PointCloud2',
        T['sensor_msgs/msg/PointCloud2'](
            header=header(5, 6, 'camera'),
            height=1,
            width=3,
            fields=[
                PF(name='z', offset=0, datatype=7, count=1),
                PF(name='i', offset=4, datatype=4, count=1),
                PF(name='x', offset=8, datatype=8, count=1),
                PF(name='y', offset=16, datatype=8, count=1),
            ],
            is_bigendian=False,
            point_step=24,
            row_step=72,
            data=np.frombuffer(points.tobytes(), dtype=np.uint8),
            is_dense=True,
        ),
        {
            'sec': 5,
            'nsec': 6,
            'frame_id': 'camera',
            'xyz': [[1.5, 0.5, 3.0], [-2.0, 4.0, 0.125], [0.25, -8.0, 9.5]],
            'point_step': 24,
        },
    ),
    (
        'geometry_msgs/msg/PoseStamped',
        T['geometry_msgs/msg/PoseStamped'](
            header=header(7, 8, 'map'),
            pose=T['geometry_msgs/msg/Pose'](
                position=T['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=3.0),
                orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.6, w=0.8),
            ),
        ),
        {'sec': 7, 'nsec': 8, 'frame_id': 'map', 't': [1.0, 2.0, 3.0], 'q': [0.0, 0.0, 0.6, 0.8]},
    ),
    (
        'geometry_msgs/msg/TransformStamped',
        tfs('world', 'tool0', 9, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0]),
        tfs_value('world', 'tool0', 9, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0]),
    ),
    (
        'tf2_msgs/msg/TFMessage',
        T['tf2_msgs/msg/TFMessage'](
            transforms=[
                tfs('world', 'base_link', 10, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
                tfs('base_link', 'camera', 11, [0.0, 0.5, 1.0], [0.5, 0.5, 0.5, 0.5]),
            ]
        ),
        {
            'transforms': [
                tfs_value('world', 'base_link', 10, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
                tfs_value('base_link', 'camera', 11, [0.0, 0.5, 1.0], [0.5, 0.5, 0.5, 0.5]),
            ]
        },
    ),
    ('std_msgs/msg/String', T['std_msgs/msg/String'](data='grasp the mug, ünïcode ok'), {'data': 'grasp the mug, ünïcode ok'}),
]

out = []
for typename, msg, value in cases:
    le = bytes(ts.serialize_cdr(msg, typename))
    be = bytes(ts.serialize_cdr(msg, typename, little_endian=False))
    ros1 = bytes(ts.cdr_to_ros1(le, typename))
    out.append({'type': typename, 'cdr_le': le.hex(), 'cdr_be': be.hex(), 'ros1': ros1.hex(), 'value': value})
print(json.dumps(out))

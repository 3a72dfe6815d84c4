"""A small recording shared by the bag tests: images, camera_info, centroids."""
import numpy as np

from vps_analysis.bag import BagWriter, camera_info_msg, image_msg, pointcloud2
from vps_centroid.camera import CameraModel

T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 66_666_667
N_FRAMES = 40
CAMERA = CameraModel(64, 48, 80.0, 81.0, 31.5, 23.5, (0.01, 0.0, 0.0, 0.0, 0.0))


def frame(i: int, dtype=np.uint8) -> np.ndarray:
    """Frame i: a ramp plus the frame number in the top-left pixel (distinct frames)."""
    img = (np.add.outer(np.arange(48), np.arange(64)) % 200).astype(dtype)
    img[0, 0] = i
    return img


def write_sample(path, n=N_FRAMES, chunk_size=1 << 20, dtype=np.uint8):
    with BagWriter(path, chunk_size=chunk_size) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo")
        bag.add_topic("/centroids", "sensor_msgs/msg/PointCloud2")
        for i in range(n):
            t = T0_NS + i * PERIOD_NS
            bag.write("/camera/image_raw", t, image_msg(frame(i, dtype), t, "cam"))
            bag.write("/camera/camera_info", t, camera_info_msg(CAMERA, t, "cam"))
            bag.write("/centroids", t + 1000, pointcloud2([0, 1], [[i, 2.0], [3.0, 4.0]], [5.0, 6.0],
                                                          stamp_ns=t, frame_id="cam"))
    return path


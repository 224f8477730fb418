"""`bag:FILE`: playback of a RealSense recording through the same pyrealsense2 pipeline, and the recorder behind
`--record FILE`.

pyrealsense2 2.59 records ROS 2 bags (`.db3`); older ROS 1 `.bag` recordings play back too. The recorder writes
what a command grabbed, from any source, through pyrealsense2's software device: a colour stream (rgb8) and a depth
stream (z16, `depth_units` metres per count) registered to the colour camera (same intrinsics, identity
extrinsics), each frame with its timestamp and frame number. Playing it back gives the same pixels, depth (to the
depth unit), intrinsics and timestamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import numpy as np
import pyrealsense2 as rs

from calib.errors import InputError
from calib.frame_sources import CapturedFrame, open_frame_source
from calib.frame_sources.realsense import RealSenseSource

RECORDING_SUFFIXES = (".db3", ".bag")
DEFAULT_DEPTH_UNITS_M = 0.001
QUEUE_TIMEOUT_MS = 5000


def open_recording(path: str, **_options) -> RealSenseSource:
    """Play back a RealSense recording (`.db3`, or an older `.bag`) frame by frame, not in real time."""
    spec = f"bag:{path}"
    if Path(path).suffix.lower() not in RECORDING_SUFFIXES:
        raise InputError(f"camera {spec}: a RealSense recording ends in .db3 (or .bag from older SDKs)")
    if not Path(path).is_file():
        raise InputError(f"camera {spec}: recording not found")
    config = rs.config()
    config.enable_device_from_file(str(path), repeat_playback=False)
    pipeline = rs.pipeline()
    try:
        profile = pipeline.start(config)
        playback = profile.get_device().as_playback()
        # Playback starts in real time: a frame read late before the switch is dropped (1 run in 12 lost the first
        # frame), so it is paused, switched, and wound back to the start.
        playback.pause()
        playback.set_real_time(False)
        playback.seek(timedelta(0))
        playback.resume()
        return RealSenseSource(spec, pipeline, profile, playback=True)
    except RuntimeError as error:
        raise InputError(f"camera {spec}: cannot play the recording with colour and depth: {error}") from None


@dataclass(frozen=True)
class DepthCamera:
    """A depth stream in its own camera, as a D435i's stereo module delivers it: K (3x3 px, no distortion), size
    (w, h) px, and T_colour_depth (4x4, m), the depth camera's pose in the colour camera."""

    K: np.ndarray
    size_px: tuple
    T_colour_depth: np.ndarray


def _intrinsics(K, dist, size_px) -> rs.intrinsics:
    """librealsense intrinsics (Brown-Conrady = OpenCV plumb_bob) of a camera matrix, coefficients and size."""
    intrinsics = rs.intrinsics()
    intrinsics.width, intrinsics.height = int(size_px[0]), int(size_px[1])
    intrinsics.fx, intrinsics.fy = float(K[0, 0]), float(K[1, 1])
    intrinsics.ppx, intrinsics.ppy = float(K[0, 2]), float(K[1, 2])
    intrinsics.model = rs.distortion.brown_conrady
    intrinsics.coeffs = [float(c) for c in np.resize(np.ravel(dist)[:5], 5)]
    return intrinsics


def _extrinsics(T_to_from) -> rs.extrinsics:
    """librealsense extrinsics (rotation column-major, translation m) of the transform from one stream's camera
    into another's."""
    extrinsics = rs.extrinsics()
    extrinsics.rotation = [float(v) for v in np.asarray(T_to_from)[:3, :3].T.ravel()]
    extrinsics.translation = [float(v) for v in np.asarray(T_to_from)[:3, 3]]
    return extrinsics


class FrameRecorder:
    """Writes CapturedFrames to a `.db3` recording; the streams are set up from the first frame written. The depth
    is registered to colour, or, with `depth_camera`, a raw depth stream of that camera (passed to `write`)."""

    def __init__(self, path, depth_units_m: float = DEFAULT_DEPTH_UNITS_M, device_name="frames recorded by calib",
                 depth_camera: DepthCamera | None = None):
        self.path = Path(path)
        if self.path.suffix.lower() != ".db3":
            raise InputError("--record: pyrealsense2 writes ROS 2 bags; give a file name ending in .db3", path)
        if not self.path.parent.is_dir():
            raise InputError("--record: the folder does not exist", path)
        self.depth_units_m, self.device_name, self.depth_camera = depth_units_m, device_name, depth_camera
        self.device = self.recorder = None
        self.count = 0

    def _start(self, frame: CapturedFrame) -> None:
        height, width = frame.rgb.shape[:2]
        colour = _intrinsics(frame.K, frame.dist, (width, height))
        depth_camera = self.depth_camera
        depth = colour if depth_camera is None else _intrinsics(depth_camera.K, np.zeros(5), depth_camera.size_px)
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, self.device_name)
        self.device.register_info(rs.camera_info.serial_number, "recording")
        self.sensors, self.profiles, self.queues = [], [], []
        for uid, (name, kind, fmt, bpp, intrinsics) in enumerate((
                ("RGB Camera", rs.stream.color, rs.format.rgb8, 3, colour),
                ("Stereo Module", rs.stream.depth, rs.format.z16, 2, depth))):
            sensor = self.device.add_sensor(name)
            stream = rs.video_stream()
            stream.type, stream.index, stream.uid = kind, 0, uid + 1
            stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = (intrinsics.width, intrinsics.height,
                                                                               30, bpp, fmt)
            stream.intrinsics = intrinsics
            self.sensors.append(sensor)
            self.profiles.append(sensor.add_video_stream(stream).as_video_stream_profile())
        self.sensors[1].add_read_only_option(rs.option.depth_units, self.depth_units_m)
        T_colour_depth = np.eye(4) if depth_camera is None else depth_camera.T_colour_depth
        self.profiles[1].register_extrinsics_to(self.profiles[0], _extrinsics(T_colour_depth))
        self.recorder = rs.recorder(str(self.path), self.device)
        for sensor, profile in zip(self.sensors, self.profiles):
            queue = rs.frame_queue(4)
            sensor.open(profile)
            sensor.start(queue)
            self.queues.append(queue)

    def write(self, frame: CapturedFrame, raw_depth_m=None, domain=rs.timestamp_domain.hardware_clock) -> None:
        """Append one frame (colour RGB uint8, depth metres or None -> zeros) with its timestamp (s); with a
        depth camera, `raw_depth_m` is that camera's depth image (metres) instead of frame.depth_m."""
        if self.device is None:
            self._start(frame)
        depth = frame.depth_m if self.depth_camera is None else raw_depth_m
        depth = np.zeros(frame.rgb.shape[:2]) if depth is None else np.nan_to_num(depth)
        counts = np.clip(np.round(depth / self.depth_units_m), 0, 65535).astype(np.uint16)
        for sensor, profile, queue, pixels, bpp in zip(self.sensors, self.profiles, self.queues,
                                                       (np.ascontiguousarray(frame.rgb, dtype=np.uint8), counts),
                                                       (3, 2)):
            video = rs.software_video_frame()
            video.pixels, video.bpp, video.stride = pixels, bpp, bpp * pixels.shape[1]
            video.timestamp, video.domain = frame.timestamp_s * 1000.0, domain
            video.frame_number, video.profile = int(frame.frame_number), profile
            if bpp == 2:
                video.depth_units = self.depth_units_m
            sensor.on_video_frame(video)
            queue.wait_for_frame(QUEUE_TIMEOUT_MS)
        self.count += 1

    def close(self) -> None:
        """Stop the streams and close the file (idempotent)."""
        if self.device is None:
            return
        for sensor in self.sensors:
            sensor.stop()
            sensor.close()
        self.recorder = self.device = None


class RecordingSource:
    """A frame source whose every grabbed frame is also written to a recording."""

    def __init__(self, source, recorder: FrameRecorder):
        self.source, self.recorder = source, recorder
        self.spec = source.spec

    def __getattr__(self, name):
        return getattr(self.source, name)

    def grab(self, timeout_s: float = 5.0) -> CapturedFrame:
        """The wrapped source's next frame, recorded."""
        frame = self.source.grab(timeout_s)
        self.recorder.write(frame)
        return frame

    def close(self) -> None:
        """Close the recording and the wrapped source."""
        self.recorder.close()
        self.source.close()


def open_camera(spec: str, record=None, **options):
    """open_frame_source(spec), recording every grabbed frame to `record` (a .db3 path) when given."""
    recorder = FrameRecorder(record) if record else None
    source = open_frame_source(spec, **options)
    return RecordingSource(source, recorder) if recorder else source

"""Video preview of a motion: frames from the project's CPU renderer, encoded by ffmpeg.

Conventions: z-up world, meters; camera azimuth / elevation in degrees as in
:mod:`goalgrasp.export.camera`. The default camera is fixed for the whole motion: it frames
every body vertex of every frame and the object, looking from the front of the body's
heading at the grasp frame on the side of the grasping hand (``motion.hand``: 45 degrees to
its right for the right hand, to its left for the left, 15 degrees above), so the hand
reaching is seen.

Hand view (``write_video(..., hand_view=True)``): a second fixed camera, :func:`hand_camera`,
frames the grasping hand (``motion.hand_vertex_ids``) as it is at ``motion.grasp_frame``,
closer and from higher up on that hand's side; its picture is inset in the top-right corner of
every frame (:data:`HAND_INSET` of the width and height, with a thin dark border), so the
output keeps its size. It costs one more render per frame, over fewer pixels.

Encoding: H.264 (``libx264``, ``yuv420p``, CRF 20; MPEG-4 part 2 if that encoder is missing)
in an ``.mp4``, through the ffmpeg binary that the PyPI package ``imageio-ffmpeg`` ships, or
an ``ffmpeg`` on ``PATH``. With neither, the frames are written as PNG files into a folder
beside ``path`` (``NAME_frames/frame_00000.png``, ...) and a one-line warning says so.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from goalgrasp.export.camera import Camera, frame_points
from goalgrasp.export.files import output_path
from goalgrasp.export.png import save_png
from goalgrasp.export.render import Ground, MeshItem, render
from goalgrasp.motion import Motion

__all__ = ["write_video", "render_frames", "default_camera", "hand_camera", "hand_side",
           "inset_size", "find_ffmpeg", "HAND_INSET"]

SKIN, OBJECT = (0.85, 0.66, 0.55), (0.25, 0.45, 0.8)
#: Colour of the support (a table), as the corpus pictures draw tables (``render.box_item``).
SUPPORT = (0.62, 0.5, 0.4)
#: Width and height of the hand-view inset as a fraction of the frame's.
HAND_INSET = 0.36
_BORDER, _BORDER_RGB = 2, (60, 60, 60)  # inset border: pixels, colour


def find_ffmpeg() -> str | None:
    """Path of an ffmpeg binary (``imageio-ffmpeg``'s, else one on PATH), or None."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return shutil.which("ffmpeg")


def hand_side(motion: Motion) -> float:
    """-1 for a right-hand motion, +1 for a left-hand one (camera azimuths turn with it)."""
    return 1.0 if motion.hand == "left" else -1.0


def default_camera(motion: Motion, size: tuple[int, int] = (640, 480),
                   azimuth_offset_deg: float | None = None, elevation_deg: float = 15.0,
                   fov_deg: float = 40.0) -> Camera:
    """A fixed camera showing the whole motion (every frame's body and the object).

    Args:
        motion: the motion.
        size: (width, height) in pixels.
        azimuth_offset_deg: camera direction relative to the body's heading at the grasp
            frame, degrees counter-clockwise (0: in front, facing the body; -45: front-right);
            None: 45 degrees towards the grasping hand (-45 for the right, 45 for the left).
        elevation_deg: degrees above the horizontal.
        fov_deg: vertical field of view, degrees.
    """
    if azimuth_offset_deg is None:
        azimuth_offset_deg = 45.0 * hand_side(motion)
    heading = math.degrees(motion.heading(motion.grasp_frame))
    step = max(1, motion.num_frames // 30)
    points = np.concatenate([motion.vertices[::step].reshape(-1, 3),
                             motion.vertices[-1], motion.object_vertices])
    return frame_points(points, heading + azimuth_offset_deg, elevation_deg, fov_deg=fov_deg,
                        width=int(size[0]), height=int(size[1]), margin=0.06)


def inset_size(size: tuple[int, int]) -> tuple[int, int]:
    """(width, height) in pixels of the hand-view inset in a frame of ``size`` (width, height)."""
    return max(2, round(size[0] * HAND_INSET)), max(2, round(size[1] * HAND_INSET))


def hand_camera(motion: Motion, size: tuple[int, int] = (230, 173),
                azimuth_offset_deg: float | None = None, elevation_deg: float = 35.0,
                fov_deg: float = 40.0, pad: float = 0.04) -> Camera:
    """A fixed close-up camera on the grasping hand as it is at the grasp frame.

    Args:
        motion: the motion (``hand_vertex_ids``, ``hand`` and ``grasp_frame`` are used).
        size: (width, height) in pixels, by default the inset of a 640x480 frame
            (:func:`inset_size`).
        azimuth_offset_deg: camera direction relative to the body's heading at the grasp
            frame, degrees counter-clockwise (0: in front, facing the body; -90: its right);
            None: 70 degrees towards the grasping hand (-70 right, 70 left).
        elevation_deg: degrees above the horizontal.
        fov_deg: vertical field of view, degrees.
        pad: meters added on every side of the hand's bounding box, so that the grasped part
            of the object is seen around it.
    """
    if azimuth_offset_deg is None:
        azimuth_offset_deg = 70.0 * hand_side(motion)
    hand = motion.vertices[motion.grasp_frame, motion.hand_vertex_ids]  # (K, 3)
    if len(hand) == 0:
        raise ValueError("the motion has no grasping-hand vertices (hand_vertex_ids is "
                         "empty); render it without hand_view.")
    lo, hi = hand.min(0) - pad, hand.max(0) + pad
    box = np.stack(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij"), -1).reshape(-1, 3)
    heading = math.degrees(motion.heading(motion.grasp_frame))
    return frame_points(np.concatenate([hand, box]), heading + azimuth_offset_deg,
                        elevation_deg, fov_deg=fov_deg, width=int(size[0]),
                        height=int(size[1]), margin=0.02)


def _paste_inset(image: np.ndarray, inset: np.ndarray) -> np.ndarray:
    """Put ``inset`` (h, w, 3) in the top-right corner of ``image`` (H, W, 3), framed."""
    h, w = inset.shape[:2]
    gap = max(_BORDER, image.shape[1] // 80)  # from the top and right edges
    y, x = gap, image.shape[1] - gap - w
    image[max(y - _BORDER, 0):y + h + _BORDER, max(x - _BORDER, 0):x + w + _BORDER] = _BORDER_RGB
    image[y:y + h, x:x + w] = inset
    return image


def render_frames(motion: Motion, camera: Camera, *, supersample: int = 1,
                  ground: Ground | None = None, hand: Camera | None = None,
                  frames: Iterable[int] | None = None) -> Iterator[np.ndarray]:
    """Yield one (H, W, 3) uint8 image per frame of ``motion`` seen from ``camera``.

    ``hand``: a second camera (e.g. :func:`hand_camera`) whose picture, of its own size (at
    most :func:`inset_size` of ``camera``'s, so that it fits), is inset in the top-right corner.
    ``frames``: the frame indices to render, in order (default: every frame).
    """
    ground = Ground() if ground is None else ground
    if hand is not None:
        fits = inset_size((camera.width, camera.height))
        if hand.width > fits[0] or hand.height > fits[1]:
            raise ValueError(f"the hand camera is {hand.width}x{hand.height} pixels but the "
                             f"inset of a {camera.width}x{camera.height} frame holds at most "
                             f"{fits[0]}x{fits[1]}; build it with size=inset_size(...).")
    scene = [MeshItem(motion.object_vertices, motion.object_faces, OBJECT, smooth=False)]
    if len(motion.support_faces):
        scene.append(MeshItem(motion.support_vertices, motion.support_faces.astype(np.int64),
                              SUPPORT, smooth=False))
    for t in range(motion.num_frames) if frames is None else frames:
        body = MeshItem(motion.vertices[t], motion.faces, SKIN, cull_back=True)
        image = render([body, *scene], camera, ground=ground, supersample=supersample)
        if hand is not None:
            inset = render([body, *scene], hand, ground=ground, supersample=supersample)
            image = _paste_inset(image, inset)
        yield image


def _encoder(ffmpeg: str) -> list[str]:
    try:
        listing = subprocess.run([ffmpeg, "-hide_banner", "-encoders"], capture_output=True,
                                 text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        listing = ""
    if "libx264" in listing:
        return ["-c:v", "libx264", "-preset", "medium", "-crf", "20"]
    return ["-c:v", "mpeg4", "-q:v", "3"]


def _encode(ffmpeg: str, path: Path, frames: Iterator[np.ndarray], size: tuple[int, int],
            fps: float) -> None:
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix or '.mp4'}")
    if path.suffix.lower() == ".gif":
        # One palette for the whole clip (ffmpeg's palettegen/paletteuse): clean colours.
        codec = ["-vf", "split[a][b];[a]palettegen[p];[b][p]paletteuse"]
    else:
        codec = ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", *_encoder(ffmpeg), "-pix_fmt",
                 "yuv420p", "-movflags", "+faststart"]
    command = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{size[0]}x{size[1]}", "-r", f"{fps:g}", "-i", "-", "-an", *codec,
               str(tmp)]
    proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        try:
            for image in frames:
                proc.stdin.write(np.ascontiguousarray(image).tobytes())
            proc.stdin.close()
        except BrokenPipeError:  # ffmpeg stopped early: its message says why
            pass
        error = proc.stderr.read().decode(errors="replace").strip().splitlines()
        if proc.wait() != 0:
            raise OSError(f"ffmpeg failed writing {path.name}: "
                          f"{error[-1] if error else 'exit code ' + str(proc.returncode)}")
        os.replace(tmp, path)
    except BaseException:
        proc.kill()
        proc.wait()
        if tmp.exists():
            tmp.unlink()
        raise


def write_video(path: str | os.PathLike[str], motion: Motion, fps: float = 30.0,
                size: tuple[int, int] = (640, 480), camera: Camera | None = None, *,
                supersample: int = 1, hand_view: bool = False, progress: bool = True) -> Path:
    """Render ``motion`` and write it as an mp4, or an animated GIF when ``path`` ends in
    ``.gif`` (atomically).

    Args:
        path: destination ``*.mp4`` or ``*.gif``; its folder must exist.
        motion: the motion.
        fps: playback frame rate (the motion's frames are not resampled).
        size: (width, height) in pixels; odd sizes are padded by one pixel for H.264.
        camera: the view; None uses :func:`default_camera` (its size is then ``size``;
            a given camera's own width and height win).
        supersample: anti-aliasing factor of the renderer (1-4; 2 is four times slower).
        hand_view: inset a close-up of the right hand at the grasp (:func:`hand_camera`) in
            the top-right corner of every frame (module docstring); the size is unchanged.
        progress: show a tqdm progress bar on stderr.
    Returns:
        The mp4 path, or the PNG frames folder when no ffmpeg is found.
    """
    path = output_path(path)
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps must be a positive number, got {fps}.")
    if len(size) != 2 or min(int(s) for s in size) < 2:
        raise ValueError(f"size must be (width, height) of at least 2 pixels, got {size}.")
    motion.validate()
    camera = default_camera(motion, size) if camera is None else camera
    hand = hand_camera(motion, inset_size((camera.width, camera.height))) if hand_view else None
    frames = render_frames(motion, camera, supersample=supersample, hand=hand)
    frames = tqdm(frames, total=motion.num_frames, desc="rendering", unit="frame",
                  disable=not progress, leave=False)
    ffmpeg = find_ffmpeg()
    if ffmpeg is not None:
        _encode(ffmpeg, path, frames, (camera.width, camera.height), fps)
        return path
    folder = path.with_name(f"{path.stem}_frames")
    warnings.warn(f"no ffmpeg found (pip install imageio-ffmpeg): writing PNG frames to "
                  f"{folder} instead of {path.name}", UserWarning, stacklevel=2)
    folder.mkdir(exist_ok=True)
    for t, image in enumerate(frames):
        save_png(folder / f"frame_{t:05d}.png", image)
    return folder

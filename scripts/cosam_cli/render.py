"""`cosam render FILE.mcap -o OUT.{mp4,gif,png}`: the recorded manipulation in 3D, replayed
into MuJoCo and rendered offscreen.

Each frame at simulated time t places the hand at the newest /hand/joint_states at or before t
and the object at the newest object pose (/sim/ground_truth/object_pose, else /object/pose) in
the scene MJCF of cosam_description, with the object of the recording's /cosam/model (else the
default model file) made by the simulator's object_geoms (any shape), and renders it with
mujoco.Renderer. Drawn into the scene as
MuJoCo user geoms, as the scene node draws them (cosam_viz.scene): the contact points, the
measured forces (/hand/contacts, cyan) and the desired ones (/cosam/grasp_forces, magenta) as
arrows of `--force-scale` [m/N] pushing at the contacts, the friction cones (translucent, green
to red with friction use), the planned path and its goal. The simulated time and the status
(/cosam/status) are drawn into the image with Pillow.

Offscreen OpenGL: MUJOCO_GL if set, else EGL, else OSMesa (probed in a child process: a
process can load only one). Exit status: 0; 1 for bad input (one line); 3 when the file is
truncated or damaged, after rendering what precedes the damage.
"""

import argparse
import contextlib
import math
import os
from pathlib import Path
import struct
import subprocess
import sys
from typing import Optional

from mcap_ros2.decoder import DecoderFactory
import numpy as np

from cosam_core.exceptions import InvalidInputError
from cosam_core.model import load_model
from cosam_description import scene_path
from cosam_ros import topics

from . import recording as rec
from .graph import CliError

JOINT_STATES = topics.JOINT_STATES
TOPICS = (
    JOINT_STATES,
    rec.TRUTH_POSE,
    rec.OBJECT_POSE,
    rec.CONTACTS,
    rec.GRASP_FORCES,
    rec.STATUS,
    rec.PATH,
    rec.MODEL,
)
FORMATS = ('.mp4', '.gif', '.png')
DEFAULT_SIZE = '640x480'
DEFAULT_FPS = 30.0
EXIT_TRUNCATED = 3
BACKENDS = ('egl', 'osmesa')
# The Debian/Ubuntu packages each backend needs.
LIBRARIES = {'egl': 'libegl1 and libegl-mesa0', 'osmesa': 'libosmesa6'}
# Makes an offscreen context; on failure prints why (one line) and exits at once, before the
# failed context's destructors run.
PROBE = """
import os, sys
try:
    import mujoco
    context = mujoco.GLContext(8, 8)
    context.make_current()
    context.free()
except Exception as exc:
    print(f'{type(exc).__name__}: {exc}'.splitlines()[0], file=sys.stderr, flush=True)
    os._exit(1)
"""
PROBE_TIMEOUT = 60.0  # [s, wall] a hang guard
REASON_LENGTH = 100  # [characters] of a backend's error quoted
LINE_WIDTH = 2.0  # [px] of the path's segments
MP4_QUALITY = 8  # imageio's libx264 quality, 0-10
TEXT_MARGIN = 6  # [px] around the overlay text
PROGRESS_WIDTH = 30  # [characters] of the progress bar
HEADER_TYPES = ('std_msgs/Header', 'std_msgs/msg/Header', 'Header')
CDR_ENCAPSULATION = 4  # [bytes] before a CDR message's first field
HEADER_STAMP_END = CDR_ENCAPSULATION + 8  # [bytes] through the stamp's sec and nanosec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `cosam render` (cosam_viz, which loads MuJoCo, is imported only to render:
    MuJoCo takes its OpenGL backend when first imported)."""
    parser.add_argument('file', type=Path, metavar='FILE.mcap', help='a recording')
    parser.add_argument(
        '-o',
        '--output',
        type=Path,
        required=True,
        metavar='OUT',
        help='OUT.mp4 (video), OUT.gif (animation) or OUT.png (one frame, '
        'or --frames N side by side)',
    )
    parser.add_argument(
        '--camera',
        metavar='NAME',
        help='a named camera of the scene MJCF '
        '(default: a free camera, see --azimuth, --elevation, --distance)',
    )
    parser.add_argument(
        '--azimuth',
        type=float,
        metavar='DEG',
        help="free camera's azimuth [deg] (default: the scene's)",
    )
    parser.add_argument(
        '--elevation',
        type=float,
        metavar='DEG',
        help="free camera's elevation [deg] (default: the scene's)",
    )
    parser.add_argument(
        '--distance',
        type=float,
        metavar='M',
        help="free camera's distance from --lookat [m] (default: the scene's)",
    )
    parser.add_argument(
        '--lookat',
        type=float,
        nargs=3,
        metavar=('X', 'Y', 'Z'),
        help="point the free camera looks at [m], world (default: the scene's centre)",
    )
    parser.add_argument(
        '--size',
        default=DEFAULT_SIZE,
        metavar='WxH',
        help='image size [px] (default: %(default)s)',
    )
    parser.add_argument(
        '--fps',
        type=float,
        default=DEFAULT_FPS,
        help='frames per second of simulated time (default: %(default)s)',
    )
    parser.add_argument(
        '--start',
        type=float,
        metavar='S',
        help='first frame [s of simulated time] (default: the first sample)',
    )
    parser.add_argument(
        '--end',
        type=float,
        metavar='S',
        help='last frame [s of simulated time] (default: the last sample)',
    )
    parser.add_argument(
        '--frames',
        type=int,
        metavar='N',
        help='with -o X.png: N frames evenly spread from --start to --end, '
        'side by side (default: 1)',
    )
    parser.add_argument(
        '--force-scale',
        type=float,
        metavar='M_PER_N',
        help="force arrow length per newton [m/N] (default: the scene node's force_scale)",
    )


# -- options ----------------------------------------------------------------------------------


def parse_size(text: str) -> tuple:
    """(width, height) [px] of 'WxH'; CliError otherwise."""
    try:
        width, height = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise CliError(f'--size {text!r} is not WxH (e.g. {DEFAULT_SIZE})') from None
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise CliError(f'--size {text}: width and height must be 16-8192 px')
    return width, height


def check_options(args: argparse.Namespace) -> tuple:
    """(format suffix, (width, height)) after checking the options; CliError names a bad one."""
    suffix = args.output.suffix.lower()
    if suffix not in FORMATS:
        raise CliError(f'{args.output}: the output must end in {", ".join(FORMATS)}')
    size = parse_size(args.size)
    if suffix == '.mp4' and (size[0] % 2 or size[1] % 2):
        raise CliError(f'--size {args.size}: an MP4 needs an even width and height')
    if not (args.fps > 0 and math.isfinite(args.fps)):
        raise CliError(f'--fps {args.fps} must be positive')
    if args.frames is not None and (suffix != '.png' or args.frames < 1):
        raise CliError('--frames N (N >= 1) is for a PNG strip (-o X.png)')
    if args.force_scale is not None and not (
        args.force_scale > 0 and math.isfinite(args.force_scale)
    ):
        raise CliError(f'--force-scale {args.force_scale} must be positive')
    free = [
        o for o in ('azimuth', 'elevation', 'distance', 'lookat') if getattr(args, o) is not None
    ]
    if args.camera is not None and free:
        raise CliError(
            f'--camera and --{free[0]} exclude each other (--{free[0]} is for the free camera)'
        )
    if args.distance is not None and not args.distance > 0:
        raise CliError(f'--distance {args.distance} must be positive')
    return suffix, size


def check_writable(path: Path) -> None:
    """CliError unless `path` can be created or overwritten (tried now, before rendering)."""
    existed = path.exists()
    try:
        with open(path, 'ab'):
            pass
    except OSError as exc:
        raise CliError(f'cannot write {path}: {exc.strerror or exc}') from None
    if not existed:
        path.unlink()


# -- offscreen OpenGL -------------------------------------------------------------------------


def gl_backend(env: dict) -> str:
    """The MUJOCO_GL backend to render with: the environment's if it is set, else the first of
    BACKENDS, that makes an offscreen context in a child process (a process can load only one
    backend, and a failed one leaves destructors that fail at exit); CliError naming the
    library to install when none does."""
    candidates = (env['MUJOCO_GL'],) if env.get('MUJOCO_GL') else BACKENDS
    reasons = []
    for backend in candidates:
        child = dict(env, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
        try:
            probe = subprocess.run(
                [sys.executable, '-c', PROBE],
                env=child,
                text=True,
                capture_output=True,
                timeout=PROBE_TIMEOUT,
            )
        except subprocess.TimeoutExpired:
            reasons.append(f'{backend}: no context in {PROBE_TIMEOUT:g} s')
            continue
        if probe.returncode == 0:
            return backend
        why = (probe.stderr.strip().splitlines() or ['failed'])[-1]
        reasons.append(f'{backend}: {why[:REASON_LENGTH]}')
    libraries = ' or '.join(LIBRARIES.get(b, f'what MUJOCO_GL={b} needs') for b in candidates)
    raise CliError(f'no offscreen OpenGL for MuJoCo ({"; ".join(reasons)}); install {libraries}')


def import_mujoco():
    """mujoco, loaded with an offscreen backend (`gl_backend`) unless already loaded."""
    if 'mujoco' not in sys.modules:
        backend = gl_backend(os.environ)
        os.environ['MUJOCO_GL'] = backend
        os.environ.setdefault('PYOPENGL_PLATFORM', backend)
    import mujoco

    return mujoco


# -- the recording ----------------------------------------------------------------------------


class Series:
    """The messages of one topic, decoded (mcap_ros2) only when a frame needs them: a message
    that starts with a std_msgs/Header has its stamp read from the CDR bytes; otherwise every
    message is decoded (`recording.Decoded`, which also gives the stamps). `times` [s] sorted,
    as recording.Decoded: the header stamps, or the log times when those are all zero."""

    def __init__(self, entries: list, notes: list, topic: str):
        self.topic, self.notes = topic, notes
        self.entries = [e for e in entries if e[0] is not None]
        self._decoded = {}
        self._decoders = {}
        stamps = _header_stamps(self.entries)
        if stamps is None:
            decoded = rec.Decoded(self.entries, notes, topic)
            self.entries = [None] * len(decoded)
            self._decoded = dict(enumerate(decoded.messages))
            stamps = decoded.times
        elif stamps.size and not np.any(stamps):
            log_times = np.array([e[1] for e in self.entries], dtype=float)
            stamps = 1e-9 * (log_times - log_times[0])
        self.order = np.argsort(stamps, kind='stable')
        self.times = np.asarray(stamps, dtype=float)[self.order]

    def __len__(self) -> int:
        return len(self.times)

    def message(self, index: int):
        """The message at `index` of `times` (None if it does not decode, with a note)."""
        position = int(self.order[index])
        if position not in self._decoded:
            schema, _, data = self.entries[position]
            try:
                decoder = self._decoders.get(schema.id)
                if decoder is None:
                    decoder = self._decoders[schema.id] = DecoderFactory().decoder_for(
                        'cdr', schema
                    )
                self._decoded[position] = decoder(data)
            except Exception as exc:  # mcap_ros2 raises several types on bad bytes
                self.notes.append(f'{self.topic}: a message failed to decode ({exc})')
                self._decoded[position] = None
        return self._decoded[position]

    def at(self, t: float):
        """The newest message stamped at or before `t` [s] (None: none yet)."""
        index = int(np.searchsorted(self.times, t + 1e-9, side='right')) - 1
        return self.message(index) if index >= 0 else None


def _header_stamps(entries: list) -> Optional[np.ndarray]:
    """[s] the header stamps of CDR messages whose type starts with a std_msgs/Header (sec,
    nanosec right after the 4-byte encapsulation), or None for another type."""
    if not entries:
        return np.zeros(0)
    definition = entries[0][0].data.decode('utf-8', 'replace').splitlines()
    fields = [ln.split() for ln in definition if ln.strip() and not ln.lstrip().startswith('#')]
    if not fields or fields[0][0] not in HEADER_TYPES:
        return None
    stamps = np.empty(len(entries))
    for i, (_, _, data) in enumerate(entries):
        order = '<' if len(data) > 1 and data[1] & 1 else '>'
        if len(data) < HEADER_STAMP_END:
            stamps[i] = np.nan
            continue
        sec, nanosec = struct.unpack_from(order + 'iI', data, CDR_ENCAPSULATION)
        stamps[i] = sec + 1e-9 * nanosec
    return stamps if np.isfinite(stamps).all() else None


class Replay:
    """The series of a recording and the newest message of each at a time."""

    def __init__(self, raw: rec.Raw, notes: list):
        self.series = {}
        for topic, entries in raw.messages.items():
            if topic == rec.MODEL:
                continue
            series = Series(entries, notes, topic)
            if len(series):
                self.series[topic] = series
        if JOINT_STATES not in self.series:
            raise CliError(f'the recording has no {JOINT_STATES}: nothing to place the hand with')
        self.pose_topic = rec.TRUTH_POSE if rec.TRUTH_POSE in self.series else rec.OBJECT_POSE
        if self.pose_topic not in self.series:
            raise CliError(
                f'the recording has no object pose ({rec.TRUTH_POSE} or {rec.OBJECT_POSE})'
            )
        models = rec.Decoded(raw.messages.get(rec.MODEL, []), notes, rec.MODEL)
        recorded = rec.recorded_models(models, notes)
        if recorded:
            self.model = recorded[0][1]
        else:
            self.model = load_model()
            notes.append(
                f'no {rec.MODEL} in the recording: the ball of the default model file '
                f'(R = {1e3 * self.model.object.radius:g} mm)'
            )
        joints, pose = self.series[JOINT_STATES].times, self.series[self.pose_topic].times
        self.first = max(joints[0], pose[0])  # [s]
        self.last = min(joints[-1], pose[-1])  # [s]

    def at(self, topic: str, t: float):
        """The newest message of `topic` stamped at or before `t` [s] (None: none yet)."""
        series = self.series.get(topic)
        return series.at(t) if series is not None else None

    def times(
        self, start: Optional[float], end: Optional[float], fps: float, frames: Optional[int]
    ) -> np.ndarray:
        """Frame times [s]: every 1/fps from start to end, or `frames` evenly spread."""
        start = self.first if start is None else start
        end = self.last if end is None else end
        if start > end or start > self.last or end < self.first:
            raise CliError(
                f'no frames between {start:g} s and {end:g} s: the recording has '
                f'hand and object from {self.first:.3f} s to {self.last:.3f} s'
            )
        start, end = max(start, self.first), min(end, self.last)
        if frames is not None:
            return np.linspace(start, end, frames) if frames > 1 else np.array([start])
        return start + np.arange(int(math.floor((end - start) * fps + 1e-9)) + 1) / fps


# -- the scene --------------------------------------------------------------------------------


class SceneRenderer:
    """MuJoCo's scene MJCF with the recorded ball, a camera, and the scene's user geoms."""

    def __init__(self, mujoco, replay: Replay, size: tuple, args: argparse.Namespace):
        # After MuJoCo took its backend.
        from cosam_sim.simulation import object_geoms
        from cosam_viz import scene as viz

        self.mujoco, self.viz = mujoco, viz
        self.replay = replay
        # Marker types drawn as a MuJoCo solid (a SPHERE marker may be scaled unequally).
        self.solids = {
            viz.SPHERE: mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            viz.CUBE: mujoco.mjtGeom.mjGEOM_BOX,
            viz.CYLINDER: mujoco.mjtGeom.mjGEOM_CYLINDER,
        }
        spec = mujoco.MjSpec.from_file(str(scene_path('scene')))
        object_geoms(spec, replay.model.object)
        self.model = spec.compile()
        self.model.vis.global_.offwidth = max(size[0], self.model.vis.global_.offwidth)
        self.model.vis.global_.offheight = max(size[1], self.model.vis.global_.offheight)
        self.data = mujoco.MjData(self.model)
        ball = self.model.geom(viz.OBJECT_GEOM).id
        joint = int(self.model.body_jntadr[self.model.geom_bodyid[ball]])
        self.ball_qpos = int(self.model.jnt_qposadr[joint])
        self.joint_qpos = {
            self.model.joint(j).name: int(self.model.jnt_qposadr[j])
            for j in range(self.model.njnt)
            if j != joint
        }
        self.camera = self._camera(args)
        style = (
            viz.SceneStyle()
            if args.force_scale is None
            else viz.SceneStyle(force_scale=args.force_scale)
        )
        self.builder = viz.SceneBuilder(
            replay.model,
            style,
            fingers=viz.fingertip_count(self.model),
            rgba=viz.geom_rgba(self.model, ball),
        )
        self.renderer = mujoco.Renderer(self.model, size[1], size[0])
        self.unknown_joints = set()
        self._path = (None, None)  # (the newest path message, its PathState)

    def _camera(self, args: argparse.Namespace):
        mujoco = self.mujoco
        camera = mujoco.MjvCamera()
        if args.camera is not None:
            names = [self.model.camera(i).name for i in range(self.model.ncam)]
            if args.camera not in names:
                known = ', '.join(names) if names else 'none'
                raise CliError(
                    f'unknown camera {args.camera!r} (named cameras of the scene: {known})'
                )
            camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            camera.fixedcamid = names.index(args.camera)
            return camera
        mujoco.mjv_defaultFreeCamera(self.model, camera)
        for option in ('azimuth', 'elevation', 'distance'):
            if getattr(args, option) is not None:
                setattr(camera, option, getattr(args, option))
        if args.lookat is not None:
            camera.lookat[:] = args.lookat
        return camera

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def frame(self, t: float, notes: list) -> np.ndarray:
        """The image (H, W, 3) uint8 of simulated time `t` [s], with its overlay."""
        mujoco, replay, viz = self.mujoco, self.replay, self.viz
        joints = replay.at(JOINT_STATES, t)
        for name, value in zip(joints.name, joints.position, strict=False) if joints else ():
            address = self.joint_qpos.get(name)
            if address is None:
                if name not in self.unknown_joints:
                    self.unknown_joints.add(name)
                    notes.append(f'{JOINT_STATES}: joint {name!r} is not in the scene, ignored')
                continue
            if math.isfinite(value):
                self.data.qpos[address] = value
        pose = replay.at(replay.pose_topic, t)
        if pose is not None:  # else: it did not decode; the ball stays where it was
            with contextlib.suppress(InvalidInputError):  # a bad pose: likewise
                position, xyzw = viz.pose_from_message(pose.pose)
                self.data.qpos[self.ball_qpos : self.ball_qpos + 3] = position
                self.data.qpos[self.ball_qpos + 3 : self.ball_qpos + 7] = np.roll(xyzw, 1)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        self.renderer.update_scene(self.data, self.camera)
        contacts = replay.at(rec.CONTACTS, t)
        forces = replay.at(rec.GRASP_FORCES, t)
        status = replay.at(rec.STATUS, t)
        desired = None
        if forces is not None:
            with contextlib.suppress(InvalidInputError):
                desired = viz.desired_from_message(forces)
        specs = self.builder.grasp_markers(
            viz.contacts_from_message(contacts) if contacts is not None else (), desired
        )
        specs += self.builder.path_markers(self._path_at(t))
        for spec in specs:
            self._add(spec)
        image = self.renderer.render()
        lines = [f't = {t:.3f} s'] + viz.status_text(
            viz.status_from_message(status) if status is not None else None
        ).splitlines()
        return overlay(image, lines)

    def _path_at(self, t: float):
        """The PathState of the newest /cosam/path at `t` [s], converted once per message."""
        msg = self.replay.at(rec.PATH, t)
        if msg is not self._path[0]:
            path = None
            if msg is not None:
                with contextlib.suppress(InvalidInputError):
                    path = self.viz.path_from_message(msg)
            self._path = (msg, path)
        return self._path[1]

    def _add(self, spec) -> None:
        """The user geoms of one marker (cosam_viz.scene.MarkerSpec) in the renderer's scene:
        arrows, line segments, spheres, cubes, cylinders, triangles; text is the overlay's."""
        viz, geom = self.viz, self.mujoco.mjtGeom
        if spec.action != viz.ADD:
            return
        rgba = np.asarray(spec.rgba, dtype=np.float32)
        if spec.kind == viz.ARROW:
            self._connector(geom.mjGEOM_ARROW, 0.5 * spec.scale[0], *spec.points, rgba)
        elif spec.kind == viz.LINE_STRIP:
            for a, b in zip(spec.points[:-1], spec.points[1:], strict=True):
                self._connector(geom.mjGEOM_LINE, LINE_WIDTH, a, b, rgba)
        elif spec.kind in self.solids:
            half = 0.5 * np.asarray(spec.scale, dtype=float)  # MuJoCo sizes are half sizes
            self._geom(
                self.solids[spec.kind],
                np.array([half[0], half[2], 0.0]) if spec.kind == viz.CYLINDER else half,
                spec.position,
                viz.matrix_from_quaternion(spec.orientation),
                rgba,
            )
        elif spec.kind == viz.TRIANGLE_LIST:
            R = viz.matrix_from_quaternion(spec.orientation)
            for a, b, c in (spec.position + spec.points @ R.T).reshape(-1, 3, 3):
                normal = np.cross(b - a, c - a)
                length = np.linalg.norm(normal)
                if length > 0.0:  # the unit triangle of mjGEOM_TRIANGLE mapped onto a, b, c
                    self._geom(
                        geom.mjGEOM_TRIANGLE,
                        np.ones(3),
                        a,
                        np.column_stack([b - a, c - a, normal / length]),
                        rgba,
                    )

    def _geom(
        self, kind, size: np.ndarray, position: np.ndarray, frame: np.ndarray, rgba: np.ndarray
    ):
        """A new user geom (None when the scene is full); size [m], frame (3, 3)."""
        scene = self.renderer.scene
        if scene.ngeom >= scene.maxgeom:
            return None
        geom = scene.geoms[scene.ngeom]
        self.mujoco.mjv_initGeom(
            geom,
            kind,
            np.asarray(size, dtype=float),
            np.asarray(position, dtype=float),
            np.asarray(frame, dtype=float).ravel(),
            rgba,
        )
        scene.ngeom += 1
        return geom

    def _connector(
        self, kind, width: float, a: np.ndarray, b: np.ndarray, rgba: np.ndarray
    ) -> None:
        """An arrow (width [m]) or a line (width [px]) from a to b [m]."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if np.linalg.norm(b - a) < 1e-9:
            return
        geom = self._geom(kind, np.zeros(3), np.zeros(3), np.eye(3), rgba)
        if geom is not None:
            self.mujoco.mjv_connector(geom, kind, width, a, b)


def overlay(image: np.ndarray, lines: list) -> np.ndarray:
    """`image` with `lines` of text at its top left on a translucent dark box (Pillow)."""
    from PIL import Image, ImageDraw, ImageFont

    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture, 'RGBA')
    font = ImageFont.load_default(size=max(10, picture.height // 30))
    text = '\n'.join(lines)
    box = draw.multiline_textbbox((TEXT_MARGIN, TEXT_MARGIN), text, font=font)
    draw.rectangle(
        (
            box[0] - TEXT_MARGIN // 2,
            box[1] - TEXT_MARGIN // 2,
            box[2] + TEXT_MARGIN // 2,
            box[3] + TEXT_MARGIN // 2,
        ),
        fill=(0, 0, 0, 140),
    )
    draw.multiline_text((TEXT_MARGIN, TEXT_MARGIN), text, font=font, fill=(255, 255, 255, 255))
    return np.asarray(picture)


# -- output -----------------------------------------------------------------------------------


class Progress:
    """A progress bar on stderr, `cosam render: [####......] 12/40 frames`: redrawn in place
    on a terminal, else one line at every tenth of the frames."""

    def __init__(self, total: int, stream=sys.stderr):
        self.total, self.stream = total, stream
        self.terminal = stream.isatty()
        self.shown = 0  # tenths of the frames shown (not on a terminal)

    def show(self, done: int) -> None:
        tenths = 10 * done // self.total
        if not self.terminal and tenths == self.shown and done != self.total:
            return
        self.shown = tenths
        filled = round(PROGRESS_WIDTH * done / self.total)
        bar = (
            f'cosam render: [{"#" * filled}{"." * (PROGRESS_WIDTH - filled)}] '
            f'{done}/{self.total} frames'
        )
        if self.terminal:
            self.stream.write('\r' + bar + ('\n' if done == self.total else ''))
        else:
            self.stream.write(bar + '\n')
        self.stream.flush()


class Output:
    """Frames to OUT.mp4 (imageio-ffmpeg), OUT.gif (Pillow) or a PNG strip (Pillow)."""

    def __init__(self, path: Path, suffix: str, fps: float):
        self.path, self.suffix, self.fps = path, suffix, fps
        self.frames: list = []
        self.writer = None
        if suffix == '.mp4':
            import imageio.v2 as imageio

            self.writer = imageio.get_writer(
                str(path),
                format='FFMPEG',
                mode='I',
                fps=fps,
                codec='libx264',
                pixelformat='yuv420p',
                quality=MP4_QUALITY,
                macro_block_size=1,
            )

    def add(self, image: np.ndarray) -> None:
        if self.writer is not None:
            self.writer.append_data(image)
        else:
            self.frames.append(image)

    def close(self) -> None:
        """Write the file; CliError when that fails."""
        from PIL import Image

        try:
            if self.writer is not None:
                self.writer.close()
            elif self.suffix == '.gif':
                images = [Image.fromarray(f) for f in self.frames]
                images[0].save(
                    self.path,
                    save_all=True,
                    append_images=images[1:],
                    loop=0,
                    duration=max(10, round(1000.0 / self.fps)),
                )
            else:
                Image.fromarray(np.concatenate(self.frames, axis=1)).save(self.path)
        except OSError as exc:
            raise CliError(f'cannot write {self.path}: {exc.strerror or exc}') from None


def render_recording(args: argparse.Namespace) -> tuple:
    """Render; returns (frames written, notes, damage or None)."""
    suffix, size = check_options(args)
    raw = rec.read_raw(args.file, TOPICS)
    notes: list = []
    replay = Replay(raw, notes)
    frames = (args.frames or 1) if suffix == '.png' else None
    times = replay.times(args.start, args.end, args.fps, frames)
    check_writable(args.output)
    mujoco = import_mujoco()
    scene = SceneRenderer(mujoco, replay, size, args)
    try:
        output = Output(args.output, suffix, args.fps)
        progress = Progress(len(times))
        for done, t in enumerate(times, start=1):
            output.add(scene.frame(float(t), notes))
            progress.show(done)
        output.close()
    finally:
        scene.close()
    damage = None
    if raw.damage:
        damage = (
            f'{args.file} is truncated or damaged ({raw.damage}); rendered up to '
            f'{times[-1]:.3f} s, its last readable sample'
        )
    return len(times), notes, damage


def run(args: argparse.Namespace) -> int:
    """Render; prints the output path (stdout) and notes (stderr); 0, or 3 for a truncated
    recording (rendered up to the damage)."""
    count, notes, damage = render_recording(args)
    for note in notes:
        print(f'cosam render: note: {note}', file=sys.stderr)
    print(args.output)
    if damage:
        print(f'cosam render: {damage}', file=sys.stderr)
        return EXIT_TRUNCATED
    return 0

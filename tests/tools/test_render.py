"""`cosam render` on recordings this test writes with the project's MCAP writer: the hand at the
scene's home grasp, the ball rising along z, tactile contacts on the ball towards the
fingertips, desired forces, status and model. The frames are real images: as many as asked,
the ball's colour rises in them as the pose does, the force arrows' colours are where the
contacts project; bad input is one line and a non-zero exit."""

import ctypes.util
import math
from pathlib import Path
import shutil
from typing import Optional

from geometry_msgs.msg import PoseStamped
import imageio_ffmpeg
import mujoco
import numpy as np
from PIL import Image
import pytest
from sensor_msgs.msg import JointState
from toolutil import RecordingWriter, run_cosam, tool_env

from cosam_cli.render import DEFAULT_FPS, DEFAULT_SIZE, EXIT_TRUNCATED
from cosam_cli.scenario import load_scenario
from cosam_cli.summary import RENDER_FRAMES, RunReport, render_run, summary_lines
from cosam_core.grasp_map import contact_frame
from cosam_core.model import Model, load_model
from cosam_description import scene_path
from cosam_msgs.msg import Contact, ContactArray, GraspForces, ManipulationStatus
from cosam_ros import topics
from cosam_ros.conversions import point, vector3
from cosam_ros.model import model_message
from cosam_viz.scene import SceneStyle
from models import SHAPE_GRASPS
from rosutil import next_domain_id

ENV = dict(tool_env(next_domain_id()), MUJOCO_GL='egl')  # cosam render talks to no graph
DURATION = 0.4  # [s] of simulated time recorded
PERIOD = 0.02  # [s] between recorded samples
LIFT = 0.03  # [m] the ball rises over DURATION
SIZE = (320, 240)  # [px]
# A side view of the grasp, slightly from above (free camera).
CAMERA = {'azimuth': 90.0, 'elevation': -20.0, 'distance': 0.35, 'lookat': (0.0, 0.0, 0.11)}
MEASURED = np.array([0.25, 0.1, 1.5])  # [N] contact frame: tangential, tangential, normal
DESIRED = np.array([0.0, 0.0, 1.2])  # [N] contact frame
BALL_RGB = np.array([0.85, 0.35, 0.2])  # the scene's ball material
CHUNK_SIZE = 8192  # [bytes]


def home() -> tuple:
    """(scene model, joint names, joint positions [rad], ball centre [m]) of the keyframe."""
    model = mujoco.MjModel.from_xml_path(str(scene_path('scene')))
    key = model.key('home')
    names = [
        model.joint(j).name
        for j in range(model.njnt)
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    return model, names, np.array(key.qpos[: len(names)]), np.array(key.qpos[-7:-4])


def tip_centres() -> np.ndarray:
    """(3, 3) [m] fingertip centres (sites finger<i>_tip) at the home keyframe."""
    model, _, _, _ = home()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key('home').id)
    mujoco.mj_kinematics(model, data)
    return np.array([data.site(f'finger{i}_tip').xpos for i in (1, 2, 3)])


def ball_centre(t: float) -> np.ndarray:
    """[m] the recorded ball centre at `t` [s]: the keyframe's, raised LIFT t / DURATION."""
    return home()[3] + np.array([0.0, 0.0, LIFT * t / DURATION])


def contact_points(centre: np.ndarray) -> tuple:
    """(points (3, 3) [m], inward normals (3, 3)) on the ball towards each fingertip."""
    radius = load_model().object.radius
    outward = tip_centres() - centre
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    return centre + radius * outward, -outward


def stamped(msg, t: float):
    msg.header.stamp.sec = int(t)
    msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
    msg.header.frame_id = topics.WORLD_FRAME
    return msg


def write_recording(
    path: Path,
    truth: bool = True,
    joints: bool = True,
    pose: bool = True,
    samples: int = None,
    with_model: bool = True,
    model: Optional[Model] = None,
) -> Path:
    """A recording of `samples` (default: DURATION / PERIOD + 1) samples every PERIOD, with
    `model` (default: the default model) on /cosam/model; the contacts are on the ball."""
    _, names, q, _ = home()
    # Small chunks, as the recorder's periodic flushes make: a cut file keeps its first ones.
    storage = RecordingWriter(path, chunk_size=CHUNK_SIZE)

    def write(topic: str, type_name: str, msg, t: float) -> None:
        storage.write(topic, type_name, msg, int(round(t * 1e9)))

    if with_model:
        recorded = model if model is not None else load_model()
        write(topics.MODEL, 'std_msgs/msg/String', model_message('/planner', recorded), 0.0)
    count = samples if samples is not None else int(round(DURATION / PERIOD)) + 1
    pose_topic = topics.GROUND_TRUTH_OBJECT_POSE if truth else topics.OBJECT_POSE
    for k in range(count):
        t = k * PERIOD
        centre = ball_centre(t)
        if joints:
            write(
                topics.JOINT_STATES,
                'sensor_msgs/msg/JointState',
                stamped(JointState(name=names, position=q.tolist()), t),
                t,
            )
        if pose:
            msg = stamped(PoseStamped(), t)
            msg.pose.position = point(centre)
            msg.pose.orientation.w = 1.0
            write(pose_topic, 'geometry_msgs/msg/PoseStamped', msg, t)
        points, normals = contact_points(centre)
        contacts = stamped(ContactArray(), t)
        contacts.contacts = [
            Contact(
                finger=i + 1,
                in_contact=True,
                point_world=point(p),
                normal_world=vector3(n),
                force_contact=vector3(MEASURED),
            )
            for i, (p, n) in enumerate(zip(points, normals, strict=True))
        ]
        write(topics.CONTACTS, 'cosam_msgs/msg/ContactArray', contacts, t)
        forces = stamped(GraspForces(), t)
        forces.contact_models = [GraspForces.CONTACT_POINT_WITH_FRICTION] * 3
        forces.contact_forces = np.tile(DESIRED, 3).tolist()
        write(topics.GRASP_FORCES, 'cosam_msgs/msg/GraspForces', forces, t)
        status = stamped(
            ManipulationStatus(
                state=ManipulationStatus.EXECUTING, progress=t / DURATION, grasp_quality=0.8
            ),
            t,
        )
        write(topics.STATUS, 'cosam_msgs/msg/ManipulationStatus', status, t)
    storage.close()
    return path


def camera_args() -> list:
    return [
        '--azimuth',
        str(CAMERA['azimuth']),
        '--elevation',
        str(CAMERA['elevation']),
        '--distance',
        str(CAMERA['distance']),
        '--lookat',
        *(str(v) for v in CAMERA['lookat']),
        '--size',
        f'{SIZE[0]}x{SIZE[1]}',
    ]


def project(points: np.ndarray, fovy: float) -> np.ndarray:
    """(n, 2) pixel (column, row) of world points [m] seen by the free camera CAMERA
    (MuJoCo's: forward from azimuth and elevation, vertical field of view fovy [deg])."""
    azimuth, elevation = math.radians(CAMERA['azimuth']), math.radians(CAMERA['elevation'])
    forward = np.array(
        [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        ]
    )
    up = np.array(
        [
            -math.sin(elevation) * math.cos(azimuth),
            -math.sin(elevation) * math.sin(azimuth),
            math.cos(elevation),
        ]
    )
    right = np.cross(forward, up)
    eye = np.array(CAMERA['lookat']) - CAMERA['distance'] * forward
    relative = np.atleast_2d(points) - eye
    depth = relative @ forward
    focal = 0.5 * SIZE[1] / math.tan(math.radians(fovy) / 2)
    return np.column_stack(
        [
            0.5 * SIZE[0] + focal * (relative @ right) / depth,
            0.5 * SIZE[1] - focal * (relative @ up) / depth,
        ]
    )


def near_segment(
    mask: np.ndarray, a: np.ndarray, b: np.ndarray, fovy: float, reach: float = 6.0
) -> int:
    """Pixels of `mask` within `reach` [px] of the projection of the segment a-b [m]."""
    start, end = project(np.array([a, b]), fovy)
    rows, columns = np.nonzero(mask)
    pixels = np.column_stack([columns, rows]).astype(float)
    direction = end - start
    along = np.clip((pixels - start) @ direction / max(direction @ direction, 1e-9), 0, 1)
    distance = np.linalg.norm(pixels - (start + along[:, None] * direction), axis=1)
    return int(np.sum(distance <= reach))


def rgb_of(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert('RGB')).astype(int)


def ball_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the ball's hue: red over 90, green and blue at the ball's ratios to it."""
    r = np.maximum(rgb[..., 0], 1)
    return (
        (rgb[..., 0] > 90)
        & (np.abs(rgb[..., 1] / r - BALL_RGB[1] / BALL_RGB[0]) < 0.07)
        & (np.abs(rgb[..., 2] / r - BALL_RGB[2] / BALL_RGB[0]) < 0.07)
    )


def magenta_mask(rgb: np.ndarray) -> np.ndarray:
    """The desired arrows' colour: red and blue high, green low."""
    return (rgb[..., 0] > 120) & (rgb[..., 2] > 120) & (rgb[..., 1] < 0.45 * rgb[..., 0])


def cyan_mask(rgb: np.ndarray) -> np.ndarray:
    """The measured arrows' colour (translucent): green and blue well above red."""
    return (
        (rgb[..., 1] > rgb[..., 0] + 50)
        & (rgb[..., 2] > rgb[..., 0] + 50)
        & (np.abs(rgb[..., 1] - rgb[..., 2]) < 60)
    )


@pytest.fixture(scope='module')
def recording(tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp('render') / 'lift.mcap')


def test_a_png_strip_has_the_frames_the_ball_rising_and_the_arrows(recording, tmp_path):
    out = tmp_path / 'strip.png'
    frames = 3
    result = run_cosam(
        ['render', str(recording), '-o', str(out), '--frames', str(frames), *camera_args()],
        env=ENV,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(out)
    assert f'{frames}/{frames} frames' in result.stderr
    rgb = rgb_of(out)
    assert rgb.shape == (SIZE[1], frames * SIZE[0], 3)
    panels = np.split(rgb, frames, axis=1)
    rows = []
    for panel in panels:
        mask = ball_mask(panel)
        assert mask.sum() > 300, mask.sum()
        rows.append(np.nonzero(mask)[0].mean())
    # The ball rises LIFT / 2 between panels: its centroid moves up (smaller rows) by about
    # the projected distance.
    model = mujoco.MjModel.from_xml_path(str(scene_path('scene')))
    fovy = model.vis.global_.fovy
    times = np.linspace(0.0, DURATION, frames)
    expected = project(np.array([ball_centre(t) for t in times]), fovy)[:, 1]
    assert np.all(np.diff(rows) < -3.0), rows
    np.testing.assert_allclose(np.diff(rows), np.diff(expected), atol=4.0)
    # The arrows' colours along each contact's arrows, in the last panel: the measured one
    # (cyan) at two contacts at least (one may be hidden behind a finger), the desired one
    # (magenta, thinner, inside the measured where they overlap) at one at least.
    last = panels[-1]
    points, normals = contact_points(ball_centre(DURATION))
    scale = SceneStyle().force_scale
    cyan, magenta = cyan_mask(last), magenta_mask(last)
    near_measured, near_desired = [], []
    for p, n in zip(points, normals, strict=True):
        R = contact_frame(p, n)[1]
        near_measured.append(near_segment(cyan, p, p - scale * (R @ MEASURED), fovy))
        near_desired.append(near_segment(magenta, p, p - scale * (R @ DESIRED), fovy))
    assert sum(count >= 10 for count in near_measured) >= 2, near_measured
    assert max(near_desired) >= 3, near_desired
    assert sum(near_measured) > 0.8 * cyan.sum(), (near_measured, cyan.sum())


def test_an_mp4_and_a_gif_have_one_frame_per_period(recording, tmp_path):
    fps = 10.0
    expected = int(DURATION * fps) + 1
    for name in ('lift.mp4', 'lift.gif'):
        out = tmp_path / name
        result = run_cosam(
            ['render', str(recording), '-o', str(out), '--fps', str(fps), *camera_args()], env=ENV
        )
        assert result.returncode == 0, result.stderr
        if name.endswith('.mp4'):
            frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
        else:
            frames = Image.open(out).n_frames
        assert frames == expected, (name, frames)


def test_start_and_end_select_the_frames(recording, tmp_path):
    out = tmp_path / 'part.gif'
    result = run_cosam(
        [
            'render',
            str(recording),
            '-o',
            str(out),
            '--fps',
            '20',
            '--start',
            '0.1',
            '--end',
            '0.2',
            '--size',
            '64x48',
        ],
        env=ENV,
    )
    assert result.returncode == 0, result.stderr
    assert Image.open(out).n_frames == 3


def object_silhouette(path: Path) -> tuple:
    """(aspect height / width, fill of its bounding rectangle) of the object's colour."""
    rows, cols = np.nonzero(ball_mask(rgb_of(path)))
    height, width = rows.max() - rows.min() + 1, cols.max() - cols.min() + 1
    return height / width, rows.size / (height * width)


def test_the_object_is_rendered_in_the_recorded_models_shape(tmp_path):
    silhouettes = {}
    for name, section in [('ball', None)] + [
        (n, SHAPE_GRASPS[n][0]) for n in ('egg', 'rounded_box')
    ]:
        model = load_model().with_overrides({'object': section}) if section else None
        path = write_recording(tmp_path / f'{name}.mcap', model=model)
        out = tmp_path / f'{name}.png'
        args = ['render', str(path), '-o', str(out), *camera_args()[:-2], '--size', '480x360']
        result = run_cosam(args, env=ENV)
        assert result.returncode == 0, result.stderr
        silhouettes[name] = object_silhouette(out)
    # Side view from slightly above: the ball round, the egg (42 mm high, 30 mm wide) tall, the
    # rounded box's silhouette filling its rectangle far more than a disc's π/4.
    assert silhouettes['ball'][0] == pytest.approx(1.0, abs=0.05), silhouettes
    assert silhouettes['egg'][0] > 1.25, silhouettes
    assert silhouettes['rounded_box'][1] > 0.8 > 0.75 > silhouettes['ball'][1], silhouettes


def test_the_ball_of_a_recording_without_model_is_the_default_one(tmp_path):
    path = write_recording(tmp_path / 'nomodel.mcap', truth=False, with_model=False)
    out = tmp_path / 'one.png'
    result = run_cosam(['render', str(path), '-o', str(out), '--size', '64x48'], env=ENV)
    assert result.returncode == 0, result.stderr
    assert 'no /cosam/model in the recording' in result.stderr
    assert rgb_of(out).shape == (48, 64, 3)


def test_a_truncated_recording_renders_up_to_the_damage(tmp_path):
    path = write_recording(tmp_path / 'whole.mcap', samples=60)
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: int(len(data) * 0.6)])
    out = tmp_path / 'cut.gif'
    result = run_cosam(
        ['render', str(cut), '-o', str(out), '--fps', '50', '--size', '64x48'], env=ENV
    )
    assert result.returncode == EXIT_TRUNCATED, result.stderr
    lines = [ln for ln in result.stderr.splitlines() if 'truncated' in ln]
    assert len(lines) == 1 and 'rendered up to' in lines[0], result.stderr
    last = float(lines[0].split('rendered up to ')[1].split(' s')[0])
    assert 0.0 < last < 59 * PERIOD
    assert Image.open(out).n_frames == int(round(last * 50)) + 1


@pytest.mark.parametrize(
    'make, args, message',
    [
        (dict(joints=False), [], 'has no /hand/joint_states'),
        (dict(pose=False), [], 'has no object pose'),
        (dict(), ['--camera', 'overhead'], "unknown camera 'overhead'"),
        (dict(), ['-o', '/nonexistent/dir/out.mp4'], 'cannot write /nonexistent/dir/out.mp4'),
        (dict(), ['--frames', '3', '-o', 'x.gif'], '--frames N'),
        (dict(), ['-o', 'x.avi'], 'must end in'),
        (dict(), ['--size', '20x'], 'is not WxH'),
        (dict(), ['--start', '5'], 'no frames between'),
    ],
)
def test_bad_input_is_one_line_and_a_non_zero_exit(tmp_path, make, args, message):
    path = write_recording(tmp_path / 'rec.mcap', samples=3, **make)
    out = [] if '-o' in args else ['-o', str(tmp_path / 'out.png')]
    size = [] if '--size' in args else ['--size', '64x48']
    result = run_cosam(['render', str(path), *out, *size, *args], env=ENV, cwd=tmp_path)
    assert result.returncode == 1, result.stderr
    assert result.stderr.count('\n') == 1 and message in result.stderr, result.stderr
    assert result.stdout == ''


def test_not_an_mcap_file_is_one_line(tmp_path):
    path = tmp_path / 'text.mcap'
    path.write_text('not a recording')
    result = run_cosam(['render', str(path), '-o', str(tmp_path / 'x.png')], env=ENV)
    assert result.returncode == 1 and result.stderr.count('\n') == 1, result.stderr
    assert 'not an MCAP file' in result.stderr


def test_no_offscreen_opengl_names_the_library_to_install(recording, tmp_path):
    # OSMesa is not installed on the test machines (EGL is): its failure is the one line.
    if ctypes.util.find_library('OSMesa'):
        pytest.skip('OSMesa is installed here')
    env = dict(ENV, MUJOCO_GL='osmesa', PYOPENGL_PLATFORM='osmesa')
    result = run_cosam(
        ['render', str(recording), '-o', str(tmp_path / 'x.png'), '--size', '64x48'], env=env
    )
    assert result.returncode == 1, result.stderr
    assert result.stderr.count('\n') == 1 and 'install libosmesa6' in result.stderr, result.stderr


def test_a_run_with_render_gets_a_video_and_a_strip_and_a_failure_is_one_note(recording, tmp_path):
    """`scripts/run --render`: the recording of the run folder rendered beside the plots;
    a recording that does not render is one note each, not the run's result."""
    run_dir = tmp_path / 'run'
    run_dir.mkdir()
    shutil.copy(recording, run_dir / 'recording.mcap')
    report = RunReport(
        load_scenario('paper_s5'),
        run_dir,
        'lockstep',
        True,
        1.0,
        load_model(),
        run_dir / 'model.yaml',
    )
    files, notes = render_run(report, ENV)
    assert files == [run_dir / 'scene.mp4', run_dir / 'scene.png'] and notes == [], notes
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(files[0]))
    assert frames == int(DURATION * DEFAULT_FPS) + 1
    width, height = (int(v) for v in DEFAULT_SIZE.split('x'))
    assert rgb_of(files[1]).shape == (height, RENDER_FRAMES * width, 3)
    lines = summary_lines(report, files, notes)
    assert f'  video: {files[0]}' in lines and f'  frames: {files[1]}' in lines
    for path in files:
        path.unlink()
    (run_dir / 'recording.mcap').write_text('not a recording')
    files, notes = render_run(report, ENV)
    assert files == [] and len(notes) == 2, notes
    assert all(n.startswith('render failed: ') and 'not an MCAP file' in n for n in notes)

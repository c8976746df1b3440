"""`cosam plot FILE.mcap`: the paper's figures 4, 7 and 8, grasp quality, the contact paths on
the object's surface (any shape, `plot_surface`), tracking error and the object state estimate
against the ground truth and the raw camera, from a recording, as PNG files (matplotlib, Agg
backend).

The object's shape and sizes (the ball's radius R of cosam_core.grasp_quality.triangle_quality,
the surface of the contact paths and the squeeze balance) are the model's that the recording
carries (/cosam/model, which every node and the run script publish); a recording without it
(made before the nodes published their model) takes the model of `--model FILE`, else the
default model file (cosam_description), and says so.
"""

import argparse
import math
from pathlib import Path
import sys
from typing import Optional

import numpy as np

from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_quality import triangle_quality
from cosam_core.model import Model, load_model

from . import recording as rec
from .graph import CliError
from .metrics import rotation_angle
from .plot_surface import SurfacePaths, draw_surface_paths, squeeze_balance_series, surface_paths

SNAPSHOTS = 6  # panels of the figure 4 sequence
DPI = 110
EXIT_BAD_MODEL = 2  # the exit status of a bad --model FILE (as `cosam run`'s)
FINGER_COLOURS = ('tab:blue', 'tab:orange', 'tab:green')
SURFACE_PATHS_FIGURE = 'contact_paths.png'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `cosam plot`."""
    parser.add_argument('file', type=Path, metavar='FILE.mcap', help='a recording')
    parser.add_argument(
        '-o',
        '--output',
        type=Path,
        metavar='DIR',
        help="directory for the PNG files (default: the recording's)",
    )
    parser.add_argument(
        '--model',
        type=Path,
        metavar='FILE',
        help='model file (the object radius of the grasp quality) for a '
        "recording without /cosam/model (default: cosam_description's "
        'config/model.yaml)',
    )


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def with_gaps(times: np.ndarray, values: np.ndarray) -> tuple:
    """`times`, `values` with NaN inserted where samples are missing (a step over 5 times the
    median step), so a gap in the recording shows as a gap, not as a straight line."""
    times, values = np.asarray(times, dtype=float), np.asarray(values, dtype=float)
    if times.size < 3:
        return times, values
    steps = np.diff(times)
    positive = steps[steps > 0]
    if not positive.size:
        return times, values
    breaks = np.nonzero(steps > 5 * np.median(positive))[0] + 1
    return np.insert(times, breaks, np.nan), np.insert(values, breaks, np.nan)


def min_span(ax, span: float) -> None:
    """Widen the y range of `ax` to at least `span` (no magnified noise, no offset)."""
    low, high = ax.get_ylim()
    if high - low < span:
        middle = 0.5 * (low + high)
        ax.set_ylim(middle - span / 2, middle + span / 2)
    ax.ticklabel_format(axis='y', useOffset=False, style='plain')


def _object_text(obj) -> str:
    """The object's shape and sizes for a note: 'R = 35 mm' for the ball."""
    if obj.is_ball:
        return f'R = {1e3 * obj.radius:g} mm'
    sizes = ', '.join(
        f'{name} {np.round(1e3 * np.asarray(value), 3).tolist()} mm'
        for name, value in obj.sizes.items()
    )
    return f'{obj.shape} {sizes}'


def _finger_label(finger: int) -> str:
    return (
        f'Finger {("One", "Two", "Three")[finger - 1]}' if 1 <= finger <= 3 else f'finger {finger}'
    )


class Plotter:
    """The figures of one recording."""

    def __init__(self, raw: rec.Raw, output: Path, model_file: Optional[Path] = None):
        self.output = output
        self.notes = []
        self.written = []
        self.decoded = rec.DecodedTopics(raw, self.notes)
        # The measured contacts, else the ground truth's.
        self.contacts, self.contacts_topic = None, rec.CONTACTS
        for topic in (rec.CONTACTS, rec.TRUTH_CONTACTS):
            self.contacts = rec.contacts_of(self.decoded, topic)
            if self.contacts is not None:
                self.contacts_topic = topic
                break
        self.truth_poses = rec.poses_of(self.decoded, rec.TRUTH_POSE)
        # The object's pose: the ground truth, else the camera's.
        self.pose = self.truth_poses or rec.poses_of(self.decoded, rec.OBJECT_POSE)
        self.model = self._model(model_file)
        self.is_ball = self.model.object.is_ball
        self.radius = self.model.object.radius  # R [m]; None for other shapes
        self._surface_paths = None

    def _model(self, model_file: Optional[Path]) -> Model:
        """The recording's model (the first node's), else `model_file`'s (None: the
        default model file's); a note when the recorded ones disagree on the object's shape or
        sizes, or when `model_file` was given but the recording's model is used and differs
        from it."""
        recorded = rec.recorded_models(self.decoded.get(rec.MODEL), self.notes)
        if not recorded:
            model = load_model(model_file)
            self.notes.append(
                f'no {rec.MODEL} in the recording: {_object_text(model.object)} from '
                + (str(model_file) if model_file else 'the default model file')
            )
            return model
        node, model = recorded[0]
        objects = {n: m.object for n, m in recorded}
        shape = (model.object.shape, model.object.sizes)
        if any((o.shape, o.sizes) != shape for o in objects.values()):
            self.notes.append(
                'the recorded models differ in the object ('
                + ', '.join(f'{n} {_object_text(o)}' for n, o in objects.items())
                + f'): that of {node}'
            )
        if model_file is not None and load_model(model_file).differences(model):
            self.notes.append(
                f'{model_file} not used: the recording carries its model ({rec.MODEL}, {node})'
            )
        return model

    def centres(self, times: np.ndarray) -> np.ndarray:
        """Object centre [m] at `times` [s] (nearest earlier pose sample)."""
        t, positions, _ = self.pose
        return positions[rec.index_at_or_before(t, times)]

    def save(self, fig, name: str) -> None:
        self.output.mkdir(parents=True, exist_ok=True)
        path = self.output / name
        fig.savefig(path, dpi=DPI)
        _pyplot().close(fig)
        self.written.append(path)

    def skip(self, figure: str, why: str) -> None:
        self.notes.append(f'{figure} skipped: {why}')

    # figure 7 ------------------------------------------------------------------------

    def contact_trajectories(self) -> None:
        """Figure 7: contact longitude and latitude on the ball over time, and the paths
        seen from above the ball (object frame)."""
        c = self.contacts
        if c is None:
            return self.skip(
                'figure 7 (contact trajectories)',
                f'no {rec.CONTACTS} or {rec.TRUTH_CONTACTS} with three contacts in the recording',
            )
        if not self.is_ball:
            return self.skip(
                'figure 7 (contact trajectories)',
                f'latitude and longitude on a ball; the object is a {self.model.object.shape} '
                f'(its contact paths: {SURFACE_PATHS_FIGURE})',
            )
        plt = _pyplot()
        fig, (ax_lon, ax_lat, ax_top) = plt.subplots(1, 3, figsize=(15, 4.6))
        lat = c.eta[:, :, 0]
        lon = np.unwrap(c.eta[:, :, 1], axis=0)
        for i, finger in enumerate(c.fingers):
            colour = FINGER_COLOURS[i % 3]
            label = _finger_label(finger)
            ax_lon.plot(*with_gaps(c.times, np.degrees(lon[:, i])), color=colour, label=label)
            ax_lat.plot(*with_gaps(c.times, np.degrees(lat[:, i])), color=colour, label=label)
            x = np.cos(lat[:, i]) * np.cos(c.eta[:, i, 1])
            y = np.cos(lat[:, i]) * np.sin(c.eta[:, i, 1])
            ax_top.plot(x, y, color=colour, label=label, linewidth=2)
            ax_top.plot(x[0], y[0], 'o', color=colour, markerfacecolor='white')
            ax_top.plot(x[-1], y[-1], 's', color=colour)
        circle = np.linspace(0, 2 * np.pi, 200)
        ax_top.plot(np.cos(circle), np.sin(circle), color='0.6', linewidth=1, label='equator')
        ax_top.set_aspect('equal')
        ax_top.set_xlim(-1.15, 1.15)
        ax_top.set_ylim(-1.15, 1.15)
        ax_top.set_title('contacts seen from above the ball (o start, ■ end)')
        ax_top.set_xlabel('x / R (object frame)')
        ax_top.set_ylabel('y / R')
        ax_lon.set_title('contact longitude on the ball')
        ax_lon.set_ylabel('longitude [deg]')
        ax_lat.set_title('contact latitude on the ball')
        ax_lat.set_ylabel('latitude [deg]')
        for ax, span in ((ax_lon, 10.0), (ax_lat, 2.0)):
            min_span(ax, span)
            ax.set_xlabel('time [s]')
            ax.grid(True, alpha=0.3)
        ax_lon.legend(loc='best', fontsize='small')
        fig.suptitle(f'Figure 7: contact trajectories ({self.contacts_topic})')
        fig.tight_layout()
        self.save(fig, 'fig7_contact_trajectories.png')

    # figure 8 ------------------------------------------------------------------------

    def grasp_forces(self) -> None:
        """Figure 8: desired (GraspForces) and measured (tactile) normal and tangential
        force of each finger over time."""
        desired = self.decoded.get(rec.GRASP_FORCES)
        measured = self.contacts if self.contacts_topic == rec.CONTACTS else None
        if desired is None and measured is None:
            return self.skip(
                'figure 8 (grasp forces)',
                f'neither {rec.GRASP_FORCES} nor {rec.CONTACTS} in the recording',
            )
        if desired is None:
            self.notes.append(f'figure 8 shows measured forces only: no {rec.GRASP_FORCES}')
        if measured is None:
            self.notes.append(f'figure 8 shows desired forces only: no {rec.CONTACTS}')
        plt = _pyplot()
        fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True, squeeze=False)
        fingers = measured.fingers if measured is not None else [1, 2, 3]
        if desired is not None:
            t_d, normal_d, tangential_d = rec.desired_forces(desired)
        for i in range(3):
            colour = FINGER_COLOURS[i]
            for col, name in enumerate(('normal', 'tangential')):
                ax = axes[i][col]
                if measured is not None:
                    f = measured.forces[:, i, :]
                    values = f[:, 2] if col == 0 else np.hypot(f[:, 0], f[:, 1])
                    ax.plot(*with_gaps(measured.times, values), color=colour, label='measured')
                if desired is not None:
                    values = normal_d[:, i] if col == 0 else tangential_d[:, i]
                    ax.plot(
                        *with_gaps(t_d, values),
                        color='black',
                        linestyle='--',
                        linewidth=1.2,
                        label='desired',
                    )
                min_span(ax, 0.2)
                ax.set_ylabel(f'{_finger_label(fingers[i])}\n{name} [N]')
                ax.grid(True, alpha=0.3)
                if i == 0:
                    ax.set_title(f'{name} force')
                    ax.legend(loc='best', fontsize='small')
        for ax in axes[-1]:
            ax.set_xlabel('time [s]')
        fig.suptitle('Figure 8: grasp forces, desired (x^d) and measured')
        fig.tight_layout()
        self.save(fig, 'fig8_grasp_forces.png')

    # figure 4 ------------------------------------------------------------------------

    def top_view(self) -> None:
        """Figure 4: the contacts projected on the xy plane at intervals (the paper's
        sequence of intermediate configurations seen from the top)."""
        c = self.contacts
        if c is None:
            return self.skip('figure 4 (top view)', 'no contacts in the recording')
        plt = _pyplot()
        instants = np.linspace(c.times[0], c.times[-1], SNAPSHOTS)
        indexes = np.unique(rec.index_at_or_after(c.times, instants))
        fig, axes = plt.subplots(1, len(indexes), figsize=(3.0 * len(indexes), 3.4), squeeze=False)
        centres = self.centres(c.times[indexes]) if self.pose is not None else None
        span = 1.6 * self.model.object.bounding_radius
        for panel, (ax, k) in enumerate(zip(axes[0], indexes, strict=True)):
            points = c.points[k]
            centre = centres[panel] if centres is not None else points.mean(axis=0)
            if centres is not None and self.is_ball:
                circle = np.linspace(0, 2 * np.pi, 200)
                ax.plot(
                    centre[0] + self.radius * np.cos(circle),
                    centre[1] + self.radius * np.sin(circle),
                    color='0.55',
                )
            triangle = np.vstack([points, points[:1]])
            ax.plot(triangle[:, 0], triangle[:, 1], color='0.3', linewidth=1)
            for i, finger in enumerate(c.fingers):
                ax.plot(
                    points[i, 0],
                    points[i, 1],
                    'o',
                    color=FINGER_COLOURS[i % 3],
                    markersize=9,
                    label=_finger_label(finger),
                )
            ax.set_xlim(centre[0] - span, centre[0] + span)
            ax.set_ylim(centre[1] - span, centre[1] + span)
            ax.set_aspect('equal')
            title = f't = {c.times[k]:.2f} s'
            if self.is_ball:
                title += f'\nquality {triangle_quality(points, self.radius):.3f}'
            ax.set_title(title, fontsize='small')
            ax.set_xticks([])
            ax.set_yticks([])
        axes[0][0].legend(loc='lower left', fontsize='x-small')
        fig.suptitle('Figure 4: contact positions seen from the top (xy plane)')
        fig.tight_layout(rect=(0, 0, 1, 0.9))
        self.save(fig, 'fig4_top_view.png')

    # quality and tracking ------------------------------------------------------------

    def quality(self) -> None:
        """Grasp quality over time: on the ball footnote 1's triangle area / optimum from the
        contacts; for every shape the squeeze balance (`grasp_quality.squeeze_balance`) of the
        contacts on the model's surface; and the controller's own figure from /cosam/status."""
        status = self.decoded.get(rec.STATUS)
        paths = self.surface_paths()
        if self.contacts is None and status is None:
            return self.skip('grasp quality', 'no contacts and no /cosam/status')
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(9, 4))
        if self.contacts is not None and self.is_ball:
            q = triangle_quality(self.contacts.points, self.radius)
            ax.plot(
                *with_gaps(self.contacts.times, q),
                color='tab:blue',
                label=f'contact triangle area / (3√3/4 R²), R = {1e3 * self.radius:.1f} mm',
            )
        if paths is not None:
            length = self.model.object.bounding_radius
            ax.plot(
                *with_gaps(paths.times, squeeze_balance_series(paths, length)),
                color='tab:green',
                label=f'squeeze balance 1 − ‖w‖²/k², ℓ = {1e3 * length:.1f} mm',
            )
        if status is not None:
            ax.plot(
                *with_gaps(status.times, [m.grasp_quality for m in status.messages]),
                color='tab:red',
                linestyle='--',
                label='/cosam/status grasp_quality',
            )
        ax.axhline(1.0, color='0.5', linewidth=1, linestyle=':', label='optimum')
        ax.set_xlabel('time [s]')
        ax.set_ylabel('grasp quality [-]')
        ax.set_title(f'grasp quality ({self.model.object.shape})')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize='small')
        fig.tight_layout()
        self.save(fig, 'grasp_quality.png')

    # the contacts on the object's surface --------------------------------------------

    def surface_paths(self) -> Optional[SurfacePaths]:
        """The contacts on the model's surface (`plot_surface.surface_paths`; computed once),
        None without contacts or an object pose."""
        if self._surface_paths is None and self.contacts is not None and self.pose is not None:
            c = self.contacts
            self._surface_paths = surface_paths(
                self.model.object.surface(), c.times, c.points, c.in_contact, self.pose
            )
        return self._surface_paths

    def contact_paths(self) -> None:
        """The contact paths on the object's surface, any shape: a chart view per patch and a
        3D view in the object frame (`plot_surface.draw_surface_paths`)."""
        paths = self.surface_paths()
        if paths is None or not paths.touching.any():
            return self.skip(
                'contact paths on the surface', 'no contacts in touch with an object pose'
            )
        plt = _pyplot()
        fig = plt.figure(figsize=(15, 4.8))
        draw_surface_paths(
            fig,
            self.model.object.surface(),
            paths,
            FINGER_COLOURS,
            [_finger_label(f) for f in self.contacts.fingers],
            f'contact paths on the {self.model.object.shape} ({self.contacts_topic}; '
            'o start, ■ end)',
        )
        fig.tight_layout()
        self.save(fig, SURFACE_PATHS_FIGURE)

    def tracking_error(self) -> None:
        """Object position and orientation error over time: from /cosam/status, and the
        ground-truth pose against the planned path (/cosam/path)."""
        status = self.decoded.get(rec.STATUS)
        against_path = self._error_against_path()
        if status is None and against_path is None:
            return self.skip(
                'tracking error',
                'no /cosam/status, and no ground-truth pose with a /cosam/path to compare it with',
            )
        plt = _pyplot()
        fig, (ax_p, ax_o) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        if status is not None:
            ax_p.plot(
                *with_gaps(status.times, [1e3 * m.position_error for m in status.messages]),
                color='tab:red',
                label='/cosam/status',
            )
            ax_o.plot(
                *with_gaps(
                    status.times, [math.degrees(m.orientation_error) for m in status.messages]
                ),
                color='tab:red',
                label='/cosam/status',
            )
        if against_path is not None:
            t, position_error, orientation_error = against_path
            ax_p.plot(
                t,
                1e3 * position_error,
                color='tab:purple',
                linestyle='--',
                label='ground truth vs /cosam/path',
            )
            ax_o.plot(
                t,
                np.degrees(orientation_error),
                color='tab:purple',
                linestyle='--',
                label='ground truth vs /cosam/path',
            )
        ax_p.set_ylabel('position error [mm]')
        ax_o.set_ylabel('orientation error [deg]')
        ax_o.set_xlabel('time [s]')
        for ax in (ax_p, ax_o):
            ax.grid(True, alpha=0.3)
            ax.legend(loc='best', fontsize='small')
        ax_p.set_title('object tracking error')
        fig.tight_layout()
        self.save(fig, 'tracking_error.png')

    # the object state estimate -------------------------------------------------------

    def estimate_error(self) -> None:
        """The object state estimate (/object/pose_estimate) and the raw camera (/object/pose)
        against the ground truth over time: the estimate's position and orientation error
        along each world axis with its ±2σ band (its covariance), the camera's error size."""
        estimate = rec.estimates_of(self.decoded, rec.OBJECT_POSE_ESTIMATE)
        if estimate is None or self.truth_poses is None:
            return self.skip(
                'estimate error', 'no /object/pose_estimate with a ground-truth pose to compare'
            )
        errors = rec.estimate_errors(estimate, self.truth_poses)
        if errors is None:
            return self.skip('estimate error', 'no /object/pose_estimate messages')
        t, sigma = errors.times, errors.sigma
        position_error, orientation_error = errors.position, errors.orientation
        plt = _pyplot()
        fig, (ax_p, ax_o) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
        camera = rec.poses_of(self.decoded, rec.OBJECT_POSE)
        if camera is not None:
            t_cam, p_cam, q_cam = camera
            t_truth, p_truth, q_truth = self.truth_poses
            at_camera = rec.index_at_or_after(t_truth, t_cam)
            p_ref, q_ref = p_truth[at_camera], q_truth[at_camera]
            ax_p.plot(
                *with_gaps(t_cam, 1e3 * np.linalg.norm(p_cam - p_ref, axis=1)),
                color='0.6',
                linewidth=0.6,
                label='camera |error|',
            )
            ax_o.plot(
                *with_gaps(
                    t_cam,
                    [
                        math.degrees(rotation_angle(tuple(a), tuple(b)))
                        for a, b in zip(q_cam, q_ref, strict=True)
                    ],
                ),
                color='0.6',
                linewidth=0.6,
                label='camera |error|',
            )
        for axis, (name, colour) in enumerate(zip('xyz', FINGER_COLOURS, strict=True)):
            for ax, error, band, scale in (
                (ax_p, position_error[:, axis], sigma[:, axis], 1e3),
                (ax_o, orientation_error[:, axis], sigma[:, 3 + axis], math.degrees(1.0)),
            ):
                tt, e = with_gaps(t, scale * error)
                _, b = with_gaps(t, 2.0 * scale * band)
                ax.plot(tt, e, color=colour, linewidth=0.9, label=f'estimate {name}')
                ax.fill_between(tt, -b, b, color=colour, alpha=0.15, linewidth=0.0)
        ax_p.set_ylabel('position error [mm]')
        ax_o.set_ylabel('orientation error [deg]')
        ax_o.set_xlabel('time [s]')
        for ax in (ax_p, ax_o):
            ax.grid(True, alpha=0.3)
            ax.legend(loc='upper right', fontsize='small', ncol=2)
        ax_p.set_title('object state estimate vs ground truth (bands: ±2σ of its covariance)')
        fig.tight_layout()
        self.save(fig, 'object_estimate.png')

    def _error_against_path(self):
        paths = self.decoded.get(rec.PATH)
        if paths is None or self.truth_poses is None:
            return None
        t, positions, quats = self.truth_poses
        plans = sorted(
            (
                (m.start_time.sec + 1e-9 * m.start_time.nanosec, m)
                for m in paths.messages
                if m.configurations and m.sample_period > 0
            ),
            key=lambda item: item[0],
        )
        if not plans:
            return None
        starts = np.array([s for s, _ in plans])
        rows = []
        for time, p, q in zip(t, positions, quats, strict=True):
            j = int(np.searchsorted(starts, time, side='right')) - 1
            if j < 0:
                continue
            start, plan = plans[j]
            k = min(
                len(plan.configurations) - 1,
                max(0, int(round((time - start) / plan.sample_period))),
            )
            d = plan.configurations[k].object_pose
            dp = np.array([d.position.x, d.position.y, d.position.z])
            dq = (d.orientation.x, d.orientation.y, d.orientation.z, d.orientation.w)
            rows.append((time, float(np.linalg.norm(p - dp)), rotation_angle(tuple(q), dq)))
        if not rows:
            return None
        data = np.array(rows)
        return data[:, 0], data[:, 1], data[:, 2]


def plot_recording(
    path: Path, output: Path, model_file: Optional[Path] = None, topics: tuple = rec.TOPICS
) -> tuple:
    """Write every figure the recording allows (reading only `topics`) to `output`;
    (written paths, notes). `model_file`: the model for a recording without /cosam/model
    (None: the default model file); InvalidInputError if it is needed and bad."""
    raw = rec.read_raw(path, topics)
    if raw.total == 0:
        raise CliError(f'{path} holds no messages')
    plotter = Plotter(raw, output, model_file)
    if raw.damage:
        plotter.notes.insert(
            0,
            f'{path} is truncated or damaged ({raw.damage}); plotted the '
            f'{raw.total} messages before it',
        )
    for figure in (
        plotter.contact_trajectories,
        plotter.grasp_forces,
        plotter.top_view,
        plotter.quality,
        plotter.contact_paths,
        plotter.tracking_error,
        plotter.estimate_error,
    ):
        figure()
    return plotter.written, plotter.notes


def run(args: argparse.Namespace) -> int:
    """Plot; prints each PNG written (stdout) and notes (stderr); 0 if any was written, 2 for
    a bad --model FILE (one line, before anything is read)."""
    try:
        if args.model is not None:
            load_model(args.model)
    except InvalidInputError as error:
        print(f'cosam plot: error: {error}', file=sys.stderr)
        return EXIT_BAD_MODEL
    if not args.file.is_file():
        raise CliError(f'{args.file}: no such file')
    output = args.output if args.output is not None else args.file.parent
    try:
        written, notes = plot_recording(args.file, output, args.model)
    except OSError as exc:
        raise CliError(f'cannot write to {output}: {exc.strerror or exc}') from None
    for note in notes:
        print(f'cosam plot: note: {note}', file=sys.stderr)
    if not written:
        raise CliError(f'nothing to plot in {args.file} (topics used: {", ".join(rec.TOPICS)})')
    for path in written:
        print(path)
    return 0

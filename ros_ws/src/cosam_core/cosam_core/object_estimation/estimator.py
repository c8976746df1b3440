"""`ObjectStateEstimator`: the object pose g_po and its covariance, sample by sample, from grasp
odometry, tactile contacts and camera frames, late frames included (see the package docstring).

Out-of-sequence camera frames (stochastic cloning): the estimator keeps the estimates of the
last `history_length` samples with their joint covariance Σ (6n × 6n, each sample's error in
its own body frame), a fixed-lag smoother run forward. A new sample's error is the previous
one's plus the odometry's (the error carries over unchanged in the body frame, `odometry`),
so its cross-covariances are the previous sample's; the measurement update of the new sample
changes its estimate by δ = T̂⁻¹ T (Gauss–Newton) and, through the cross-covariances U = Σ[:, k],
every kept sample: mean by U P̂⁻¹ δ, Σ by − U P̂⁻¹ (P̂ − P) P̂⁻¹ Uᵀ (the Kalman update of the
stacked state for a measurement of sample k alone). A frame captured at kept sample s that
arrives later is one Kalman update of the stacked state with the residual log6(T_c⁻¹ T_s) at
s's current (smoothed) estimate: every kept sample, the newest included, gets what the frame
would have given on time, to first order in the correction (no sample is recomputed: the
later samples' contact linearisations stay where they were). The cost of a sample is one
rank-6 update of Σ, whatever the latency. Frames captured before the oldest kept sample, or
at a sample that had no step, are dropped (counted in `StepReport.dropped_frames`). Until the
estimator has an estimate (no prior, no frame yet) it keeps the samples' inputs; the first
frame initialises it at its capture sample and the kept samples after it are stepped through.
"""

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cosam_core.exceptions import InvalidInputError
from cosam_core.object_estimation.config import (
    CameraFrame,
    EstimatorConfig,
    EstimatorNotReadyError,
    EstimatorStatus,
    PoseEstimate,
    StepReport,
    TactileContacts,
    checked_covariance,
    checked_pose,
    checked_poses,
)
from cosam_core.object_estimation.measurements import fuse_measurements, pose_linearisation
from cosam_core.object_estimation.odometry import grasp_odometry, predict
from cosam_core.surfaces import Surface

# Largest m·n·k of a matrix product that OpenBLAS computes on one thread (its
# GEMM_MULTITHREAD_THRESHOLD 4 × 65536).
GEMM_SINGLE_THREAD_SIZE = 262144


@dataclass(eq=False)
class _Inputs:
    """A sample's inputs, kept while the estimator has no estimate yet."""

    sample: int
    tips: tuple[pin.SE3, ...]
    contacts: TactileContacts
    frames: list[CameraFrame]


@dataclass(eq=False)
class _Clones:
    """The kept samples: slot of each sample (oldest first), each slot's reference pose T_ref
    and mean offset o (estimate T_ref · exp6(o)), and the joint covariance Σ (6n, 6n) of the
    slots' errors (slots not in use have zero rows); the newest sample's inputs."""

    order: deque
    slots: dict
    references: list
    offsets: np.ndarray
    covariance: np.ndarray
    tips: tuple
    contacts: TactileContacts
    rotation_rate: np.ndarray | None = None  # the last odometry's [rad/s], body frame

    def estimate(self, slot: int) -> PoseEstimate:
        block = slice(6 * slot, 6 * slot + 6)
        P = self.covariance[block, block]
        return PoseEstimate(self.references[slot] * pin.exp6(self.offsets[slot]), 0.5 * (P + P.T))


class ObjectStateEstimator:
    """Estimator of the object pose g_po = T_world_object with a 6×6 covariance (object body
    frame, [v; ω]) from the fingertips' forward kinematics, the tactile contacts and the
    camera (docs/estimation.md).

    surface: the object's surface in its body frame (`cosam_core.surfaces`, e.g. the model's
    `ObjectModel.surface()`); config: `EstimatorConfig`; prior: an optional `PoseEstimate` of
    the object at the first sample (T_world_object, covariance [m², rad²]), from which the
    contacts initialise the estimate; without it the first camera frame does.
    """

    def __init__(
        self, surface: Surface, config: EstimatorConfig, prior: PoseEstimate | None = None
    ):
        if not isinstance(surface, Surface):
            raise InvalidInputError(
                f'surface must be a cosam_core.surfaces.Surface, got {type(surface).__name__}',
                surface,
            )
        if not isinstance(config, EstimatorConfig):
            raise InvalidInputError('config must be an EstimatorConfig', config)
        self.surface = surface
        self.config = config
        self.prior = (
            None
            if prior is None
            else PoseEstimate(
                checked_pose(prior[0], 'prior.T_world_object'),
                checked_covariance(prior[1], 'prior.covariance'),
            )
        )
        self._camera_information = config.camera_information()
        self._clones: _Clones | None = None
        self._pending: deque[_Inputs] = deque()
        self._last_sample: int | None = None
        self._report: StepReport | None = None
        self._dropped = 0
        self._fingers: int | None = None

    @property
    def report(self) -> StepReport | None:
        """What the last `step` did (None before the first)."""
        return self._report

    @property
    def status(self) -> EstimatorStatus:
        """The status of the last sample (`EstimatorStatus`)."""
        return EstimatorStatus.UNINITIALISED if self._report is None else self._report.status

    @property
    def has_estimate(self) -> bool:
        """True once there is an estimate (`estimate` is not None), without making it."""
        return self._clones is not None

    @property
    def estimate(self) -> PoseEstimate | None:
        """The estimate of the last sample (None if there is none yet)."""
        clones = self._clones
        return None if clones is None else clones.estimate(clones.slots[clones.order[-1]])

    def estimate_at(self, k: int) -> PoseEstimate | None:
        """The estimate of kept sample k given everything fused so far (the later samples'
        contacts and late frames included: smoothed), or None if k is not kept or had no
        estimate."""
        clones = self._clones
        if clones is None or k not in clones.slots:
            return None
        return clones.estimate(clones.slots[k])

    def step(
        self,
        k: int,
        T_world_tips: Sequence[pin.SE3],
        contacts: TactileContacts,
        camera: CameraFrame | Sequence[CameraFrame] | None = None,
    ) -> tuple[pin.SE3, np.ndarray]:
        """Fuse control sample k: the tip frames g_pf_i(θ(k)) (`hand_model.fingertip_poses`),
        the tactile contacts at k, and the camera frames that arrived at k (captured at k or
        earlier: late ones are fused at their capture sample, module docstring). Samples must
        increase; they may skip (the odometry then spans the gap).

        Returns (T_world_object, covariance (6, 6)) of sample k; `report` says what it rests
        on. Raises EstimatorNotReadyError while there is no estimate (no prior and no camera
        frame yet), InvalidInputError for malformed input. A step that raises leaves the
        estimator as it was.
        """
        k = self._checked_sample(k)
        tips = self._checked_tips(T_world_tips, contacts)
        frames = _checked_frames(camera, k)
        on_time = [f for f in frames if f.capture_sample == k]
        late = [f for f in frames if f.capture_sample != k]
        if self._clones is None:
            report, clones = self._initialise(k, tips, contacts, on_time, late)
        else:
            report, clones = self._advance(self._clones, k, tips, contacts, on_time, late)
        # Nothing below raises: the step is committed.
        self._last_sample = k
        self._dropped += report.dropped_frames
        self._report = StepReport(
            report.sample,
            report.status,
            report.contacts,
            report.odometry_contacts,
            report.camera_frames,
            report.iterations,
            report.late_samples,
            self._dropped,
        )
        if clones is None:
            raise EstimatorNotReadyError(
                f'no estimate at sample {k}: no prior and no camera frame yet', k
            )
        self._clones = clones
        self._pending.clear()
        return self.estimate

    def _initialise(
        self,
        k: int,
        tips: tuple[pin.SE3, ...],
        contacts: TactileContacts,
        on_time: list[CameraFrame],
        late: list[CameraFrame],
    ) -> tuple[StepReport, _Clones | None]:
        """The step of a sample while there is no estimate: keep the inputs; the prior (at
        the first sample) or the earliest kept sample with a frame starts the estimate, and
        the kept samples after it are stepped through. A frame captured before every kept
        sample (the estimator started after it was taken) starts it at the oldest kept
        sample, its covariance grown by what the object may have moved since (the unobserved
        speeds over the gap). The kept inputs change only when the step is committed."""
        pending = list(self._pending)
        if pending and pending[-1].sample == k:
            # The same sample again (it had no estimate): its inputs replaced, frames kept.
            on_time = pending.pop().frames + on_time
        by_sample = {inputs.sample: index for index, inputs in enumerate(pending)}
        frames_at = {index: list(inputs.frames) for index, inputs in enumerate(pending)}
        dropped = 0
        latest = 0
        oldest = pending[0].sample if pending else k
        earlier = []
        for frame in late:
            index = by_sample.get(frame.capture_sample)
            if index is None:
                if frame.capture_sample < oldest and self.prior is None:
                    earlier.append(frame)
                else:
                    dropped += 1
                continue
            frames_at[index].append(frame)
            latest = max(latest, k - frame.capture_sample)
        pending.append(_Inputs(k, tips, contacts, list(on_time)))
        frames_at[len(pending) - 1] = list(on_time)
        initial = None
        if self._last_sample is None and self.prior is not None:
            start = len(pending) - 1
        else:
            start = next((i for i in range(len(pending)) if frames_at[i]), None)
            if earlier and (start is None or start > 0):
                frame = max(earlier, key=lambda f: f.capture_sample)
                dropped += len(earlier) - 1
                gap = (oldest - frame.capture_sample) * self.config.sample_period
                moved = np.array(
                    [self.config.unobserved_speed * gap] * 3
                    + [self.config.unobserved_angular_speed * gap] * 3
                )
                initial = PoseEstimate(
                    frame.T_world_object, self.config.camera_covariance() + np.diag(moved**2)
                )
                start = 0
                latest = max(latest, k - frame.capture_sample)
            else:
                dropped += len(earlier)
        if start is None:
            self._pending = deque(
                [
                    _Inputs(inputs.sample, inputs.tips, inputs.contacts, frames_at[i])
                    for i, inputs in enumerate(pending)
                ][-self.config.history_length :]
            )
            return StepReport(k, EstimatorStatus.UNINITIALISED, dropped_frames=dropped), None
        first = pending[start]
        report, clones = self._first(first, frames_at[start], initial)
        for index in range(start + 1, len(pending)):
            inputs = pending[index]
            report, clones = self._advance(
                clones, inputs.sample, inputs.tips, inputs.contacts, frames_at[index], []
            )
        return (
            StepReport(
                report.sample,
                report.status,
                report.contacts,
                report.odometry_contacts,
                sum(len(frames_at[i]) for i in range(start, len(pending)))
                if start < len(pending) - 1
                else report.camera_frames,
                report.iterations,
                latest,
                dropped,
            ),
            clones,
        )

    def _first(
        self, inputs: _Inputs, frames: list[CameraFrame], initial: PoseEstimate | None = None
    ) -> tuple[StepReport, _Clones]:
        """The first estimate, at inputs.sample: from `initial` (an earlier frame's), the
        prior, else the first frame."""
        config = self.config
        from_prior = initial is not None or (self._last_sample is None and self.prior is not None)
        if initial is not None:
            prediction = initial
        elif from_prior:
            prediction = self.prior
        else:
            prediction = PoseEstimate(frames[0].T_world_object, config.camera_covariance())
        n = config.history_length
        clones = _Clones(
            deque([inputs.sample]),
            {inputs.sample: 0},
            [prediction.T_world_object] + [None] * (n - 1),
            np.zeros((n, 6)),
            np.zeros((6 * n, 6 * n)),
            inputs.tips,
            inputs.contacts,
        )
        clones.covariance[0:6, 0:6] = prediction.covariance
        count, posterior, iterations = self._update(
            inputs, prediction, frames if from_prior else frames[1:]
        )
        self._commit_update(clones, 0, prediction, posterior)
        tracking = frames or count or initial is not None
        status = EstimatorStatus.TRACKING if tracking else EstimatorStatus.ODOMETRY
        return StepReport(inputs.sample, status, count, 0, len(frames), iterations), clones

    def _advance(
        self,
        clones: _Clones,
        k: int,
        tips: tuple[pin.SE3, ...],
        contacts: TactileContacts,
        on_time: list[CameraFrame],
        late: list[CameraFrame],
    ) -> tuple[StepReport, _Clones]:
        """One sample on top of `clones`: late frames, the odometry's prediction, the
        measurement update; returns the report and the clones (changed only once nothing can
        raise any more)."""
        config = self.config
        offsets, covariance = clones.offsets, clones.covariance
        dropped, fused, latest = 0, 0, 0
        for frame in late:
            slot = clones.slots.get(frame.capture_sample)
            if slot is None:
                dropped += 1
                continue
            offsets, covariance = self._late_frame(clones, offsets, covariance, slot, frame)
            fused += 1
            latest = max(latest, k - frame.capture_sample)
        previous_sample = clones.order[-1]
        previous_slot = clones.slots[previous_sample]
        block = slice(6 * previous_slot, 6 * previous_slot + 6)
        P_previous = covariance[block, block]
        before = PoseEstimate(
            clones.references[previous_slot] * pin.exp6(offsets[previous_slot]),
            0.5 * (P_previous + P_previous.T),
        )
        dt = (k - previous_sample) * config.sample_period
        fingers = np.flatnonzero(contacts.in_contact & clones.contacts.in_contact)
        odometry = grasp_odometry(
            before.T_world_object,
            [clones.tips[i] for i in fingers],
            [tips[i] for i in fingers],
            clones.contacts.points[fingers],
            contacts.points[fingers],
            dt,
            config,
            None if clones.rotation_rate is None else clones.rotation_rate * dt,
        )
        prediction = predict(before, odometry, dt, config)
        count, posterior, iterations = self._update(
            _Inputs(k, tips, contacts, on_time), prediction, on_time
        )
        # Commit (nothing below raises, so `clones` is changed in place): a new clone of the
        # previous sample's errors, then the update spread to every kept sample.
        order, slots = clones.order, clones.slots
        if len(order) < config.history_length:
            slot = len(order)
        else:
            slot = slots.pop(order.popleft())
        column = covariance[:, block].copy()
        new = slice(6 * slot, 6 * slot + 6)
        covariance[:, new] = column
        covariance[new, :] = column.T
        covariance[new, new] = prediction.covariance
        offsets[slot] = 0.0
        clones.references[slot] = prediction.T_world_object
        order.append(k)
        slots[k] = slot
        clones.offsets, clones.covariance = offsets, covariance
        clones.tips, clones.contacts = tips, contacts
        clones.rotation_rate = odometry.displacement[3:6] / dt if len(fingers) else None
        self._commit_update(clones, slot, prediction, posterior)
        result = clones
        status = (
            EstimatorStatus.TRACKING if count or on_time or fused else EstimatorStatus.ODOMETRY
        )
        return (
            StepReport(
                k,
                status,
                count,
                odometry.contacts,
                len(on_time) + fused,
                iterations,
                latest,
                dropped,
            ),
            result,
        )

    def _update(
        self, inputs: _Inputs, prediction: PoseEstimate, frames: list[CameraFrame]
    ) -> tuple[int, PoseEstimate | None, int]:
        """The measurement update of a sample (Gauss–Newton over its contacts and on-time
        frames): (contacts fused, posterior or None if there was nothing to fuse, steps)."""
        config = self.config
        contacts = inputs.contacts
        used = contacts.in_contact
        count = contacts.count
        if count < config.min_contacts:
            used = np.zeros_like(used)
            count = 0
        if count == 0 and not frames:
            return 0, None, 0
        fused = fuse_measurements(
            prediction,
            self.surface,
            contacts.points[used],
            contacts.normals[used],
            frames,
            config,
        )
        return count, fused.estimate, fused.iterations

    @staticmethod
    def _commit_update(
        clones: _Clones, slot: int, prediction: PoseEstimate, posterior: PoseEstimate | None
    ) -> None:
        """The measurement update of `slot` spread to every kept sample (module docstring),
        in place on `clones` (its arrays are this step's own)."""
        if posterior is None:
            return
        block = slice(6 * slot, 6 * slot + 6)
        used = 6 * len(clones.order)  # slots are filled in order: the first ones are in use
        U = clones.covariance[:used, block].copy()
        P_hat_inverse = np.linalg.inv(prediction.covariance)
        delta = pin.log6(prediction.T_world_object.actInv(posterior.T_world_object)).vector
        M = P_hat_inverse - P_hat_inverse @ posterior.covariance @ P_hat_inverse
        UM = U @ M
        # In row chunks of a single-threaded BLAS product: OpenBLAS threads larger ones, and
        # its threads cost far more than they save at these sizes on a busy machine.
        chunk = max(6, GEMM_SINGLE_THREAD_SIZE // (6 * used))
        for start in range(0, used, chunk):
            rows = slice(start, min(start + chunk, used))
            clones.covariance[rows, :used] -= UM[rows] @ U.T
        clones.offsets[: used // 6] += (U @ (P_hat_inverse @ delta)).reshape(-1, 6)
        clones.covariance[block, block] = posterior.covariance
        clones.offsets[slot] = 0.0
        clones.references[slot] = posterior.T_world_object

    def _late_frame(
        self,
        clones: _Clones,
        offsets: np.ndarray,
        covariance: np.ndarray,
        slot: int,
        frame: CameraFrame,
    ) -> tuple[np.ndarray, np.ndarray]:
        """A late frame of kept `slot`: one Kalman update of every kept sample with the
        residual log6(T_c⁻¹ T_s) at the slot's current estimate (new arrays)."""
        block = slice(6 * slot, 6 * slot + 6)
        offset = offsets[slot]
        T_s = clones.references[slot] * pin.exp6(offset)
        r, J_log, _ = pose_linearisation(T_s, frame.T_world_object, self._camera_information)
        J = J_log @ pin.Jexp6(offset)
        used = 6 * len(clones.order)
        column = covariance[:used, block]
        S = J @ covariance[block, block] @ J.T + self.config.camera_covariance()
        gain = np.linalg.solve(S, J @ column.T).T  # Σ[:, s] Jᵀ S⁻¹ (6n, 6)
        offsets = offsets.copy()
        offsets[: used // 6] -= (gain @ r).reshape(-1, 6)
        covariance = covariance.copy()
        JC = J @ column.T
        chunk = max(6, GEMM_SINGLE_THREAD_SIZE // (6 * used))
        for start in range(0, used, chunk):
            rows = slice(start, min(start + chunk, used))
            covariance[rows, :used] -= gain[rows] @ JC
        return offsets, covariance

    def _checked_sample(self, k: int) -> int:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise InvalidInputError(f'the sample k must be an integer >= 0, got {k!r}', k)
        # Before the first estimate a sample may be stepped again (a frame came after it).
        again = k == self._last_sample and self._clones is None
        if self._last_sample is not None and k <= self._last_sample and not again:
            raise InvalidInputError(f'sample {k} does not follow sample {self._last_sample}', k)
        return int(k)

    def _checked_tips(
        self, T_world_tips: Sequence[pin.SE3], contacts: TactileContacts
    ) -> tuple[pin.SE3, ...]:
        if not isinstance(contacts, TactileContacts):
            raise InvalidInputError('contacts must be TactileContacts', contacts)
        tips = checked_poses(T_world_tips, 'T_world_tips')
        if len(tips) != len(contacts.in_contact):
            raise InvalidInputError(
                f'{len(tips)} tip frames for {len(contacts.in_contact)} contacts', T_world_tips
            )
        if self._fingers is None:
            self._fingers = len(tips)
        elif len(tips) != self._fingers:
            raise InvalidInputError(
                f'{len(tips)} fingers where there were {self._fingers}', T_world_tips
            )
        return tips


def _checked_frames(
    camera: CameraFrame | Sequence[CameraFrame] | None, k: int
) -> list[CameraFrame]:
    if camera is None:
        return []
    frames = [camera] if isinstance(camera, CameraFrame) else list(camera)
    for frame in frames:
        if not isinstance(frame, CameraFrame):
            raise InvalidInputError('camera must be a CameraFrame or a sequence of them', frame)
        if frame.capture_sample > k:
            raise InvalidInputError(
                f'a camera frame captured at sample {frame.capture_sample} '
                f'cannot arrive at sample {k}',
                frame,
            )
    return frames

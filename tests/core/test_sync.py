"""cosam_ros.sync (pure logic): a sample's callback runs once, only with inputs of that
sample, for the newest complete sample; stale incomplete samples are dropped and counted;
old inputs are forgotten."""

import pytest

from cosam_ros.sync import PRUNE_FRACTION, SampleSynchronizer, vision_sample


class Recorder:
    def __init__(self):
        self.calls = []

    def __call__(self, k, inputs):
        self.calls.append((k, dict(inputs)))


def synchronizer(history=200, frame_period=1, latency=0):
    done = Recorder()
    sync = SampleSynchronizer(
        'joint_states',
        {'contacts': None, 'pose': lambda k: vision_sample(k, frame_period, latency)},
        done,
        history=history,
    )
    return sync, done


def test_a_sample_runs_once_when_its_last_input_comes_in_any_order():
    sync, done = synchronizer()
    sync.add('pose', 3, 'pose 3')
    sync.add('joint_states', 3, 'joints 3')
    assert done.calls == []
    sync.add('contacts', 3, 'contacts 3')
    assert done.calls == [
        (3, {'joint_states': 'joints 3', 'contacts': 'contacts 3', 'pose': 'pose 3'})
    ]
    sync.add('joint_states', 3, 'joints 3 re-sent')  # a re-sent sample is not run again
    sync.add('contacts', 3, 'contacts 3 re-sent')
    assert len(done.calls) == 1


def test_inputs_of_another_sample_are_never_mixed_in():
    sync, done = synchronizer()
    sync.add('joint_states', 4, 'joints 4')
    sync.add('contacts', 5, 'contacts 5')
    sync.add('pose', 4, 'pose 4')
    assert done.calls == []


def test_vision_uses_the_newest_frame_available_at_k():
    assert [vision_sample(k, 5, 2) for k in (0, 1, 2, 6, 7, 12)] == [-1, -1, 0, 0, 5, 10]
    sync, done = synchronizer(frame_period=5, latency=2)
    sync.add('pose', 5, 'frame 5')
    for k in (7, 8):
        sync.add('joint_states', k, f'joints {k}')
        sync.add('contacts', k, f'contacts {k}')
    assert [(k, i['pose']) for k, i in done.calls] == [(7, 'frame 5'), (8, 'frame 5')]


def test_a_stale_incomplete_sample_is_dropped_and_counted():
    sync, done = synchronizer()
    sync.add('joint_states', 1, 'joints 1')  # never gets its contacts
    for k in (2, 3):
        sync.add('joint_states', k, f'joints {k}')
        sync.add('pose', k, f'pose {k}')
        sync.add('contacts', k, f'contacts {k}')
    assert [k for k, _ in done.calls] == [2, 3]
    assert sync.dropped == 1
    sync.add('contacts', 1, 'contacts 1')  # too late: 1 is older than done
    assert [k for k, _ in done.calls] == [2, 3]


def test_negative_samples_are_ignored():
    sync, done = synchronizer()
    for name in ('joint_states', 'contacts', 'pose'):
        sync.add(name, -1, 'before t = 0')
    assert done.calls == [] and all(not table for table in sync.store.values())


@pytest.mark.parametrize('history', [10, 200])
def test_old_inputs_are_forgotten_within_the_history_bound(history):
    sync, done = synchronizer(history=history)
    for k in range(5 * history):
        for name in ('joint_states', 'contacts', 'pose'):
            sync.add(name, k, k)
        kept = max(len(table) for table in sync.store.values())
        assert kept <= history * (1 + PRUNE_FRACTION) + 2
    assert len(done.calls) == 5 * history
    assert not sync.store['joint_states']  # done ticks are not kept


def test_a_camera_frame_older_than_the_default_history_is_kept_when_the_key_needs_it():
    # Frames every 300 samples (e.g. 0.6 s at T0 = 2 ms): the node keeps that much history.
    frame_period, latency = 300, 0
    done = Recorder()
    sync = SampleSynchronizer(
        'joint_states',
        {'contacts': None, 'pose': lambda k: vision_sample(k, frame_period, latency)},
        done,
        history=latency + frame_period + 200,
    )
    sync.add('pose', 0, 'frame 0')
    for k in range(frame_period):
        sync.add('joint_states', k, k)
        sync.add('contacts', k, k)
    assert len(done.calls) == frame_period
    assert all(inputs['pose'] == 'frame 0' for _, inputs in done.calls)


def test_the_tick_of_the_last_sample_done_coming_again_calls_on_repeat_alone():
    """A re-sent tick of the last sample done calls on_repeat(k) (the node sends its outputs
    of k again), never the callback; a re-sent older tick, another input re-sent and a tick
    before any sample was done call nothing."""
    done, repeated = Recorder(), []
    sync = SampleSynchronizer('joint_states', {'contacts': None}, done, on_repeat=repeated.append)
    sync.add('joint_states', 0, 'joints 0')
    assert repeated == [] and done.calls == []  # not done yet: waiting, not a repeat
    sync.add('contacts', 0, 'contacts 0')
    sync.add('joint_states', 0, 'joints 0 re-sent')
    sync.add('contacts', 0, 'contacts 0 re-sent')
    assert repeated == [0] and [k for k, _ in done.calls] == [0]
    for name in ('joint_states', 'contacts'):
        sync.add(name, 1, f'{name} 1')
    sync.add('joint_states', 0, 'joints 0 again')  # older than the last done: ignored
    sync.add('joint_states', 1, 'joints 1 re-sent')
    assert repeated == [0, 1] and [k for k, _ in done.calls] == [0, 1]

"""The bisection of an empirical limit with a second worker (lmi_ptc.studies.empirical._bisect):
the run that the next step needs if this one converges is started beside the run this step
needs; the steps, their records and the result are those of the bisection without it."""

from concurrent.futures import ThreadPoolExecutor
import threading
import time

import pytest

from lmi_ptc.studies.empirical import _bisect


class Trials:
    """A fake trial (converged below ``limit``) that notes what ran and how many at once."""

    def __init__(self, limit, pause=0.0):
        self.limit, self.pause = limit, pause
        self.started, self.in_flight, self.most = [], 0, 0
        self.lock = threading.Lock()

    def __call__(self, s):
        with self.lock:
            self.started.append(s)
            self.in_flight += 1
            self.most = max(self.most, self.in_flight)
        time.sleep(self.pause)
        with self.lock:
            self.in_flight -= 1
        return {"max_delta_theta": s, "converged": s < self.limit}


def _run(limit, workers, pause=0.0, **kw):
    trials, records = Trials(limit, pause), []
    args = dict(dict(upper_start=0.95, rtol=0.02, max_runs=14), **kw)
    with ThreadPoolExecutor(workers) as pool:
        lo, hi = _bisect(trials, record=records.append, pool=pool if workers > 1 else None,
                         **args)
    return (lo, hi), [r["max_delta_theta"] for r in records], trials


@pytest.mark.parametrize("limit", [0.01, 0.3, 0.5, 0.62, 0.8906, 0.9203, 0.96])
@pytest.mark.parametrize("max_runs", [1, 3, 14])
def test_two_workers_give_the_steps_and_result_of_one(limit, max_runs):
    serial, serial_steps, serial_trials = _run(limit, 1, max_runs=max_runs)
    both, steps, trials = _run(limit, 2, max_runs=max_runs)
    assert both == serial and steps == serial_steps
    assert serial_trials.started == serial_steps            # one worker: only what it records
    assert set(steps) <= set(trials.started)                # the others were dropped
    assert len(steps) <= max_runs


def test_a_step_that_converges_has_its_next_run_started_already():
    """The limit 0.88, the pattern of the example's Theorem 3 design: 0.95 fails, then 0.475,
    0.7125 and 0.83125 converge, 0.890625 fails, 0.8609375 and 0.87578125 converge."""
    _, steps, trials = _run(0.88, 2, pause=0.05)
    assert steps == pytest.approx([0.95, 0.475, 0.7125, 0.83125, 0.890625, 0.8609375,
                                   0.87578125], rel=1e-12)
    assert trials.most == 2                                   # two runs at a time
    # the one guess that did not come true: 0.890625 converging (the first guess, that 0.95
    # does not converge, came true; the last step guesses nothing: the bracket is narrow
    # enough whatever its verdict)
    assert [s for s in trials.started if s not in steps] == pytest.approx(
        [0.5 * (0.890625 + 0.95)], rel=1e-12)


@pytest.mark.parametrize("max_runs", [1, 2, 3])
def test_no_guess_is_started_beyond_the_run_budget(max_runs):
    """The limit 0.94: every step after the first converges, so every guess comes true and no
    run beyond the ones recorded may start, the budget's last included."""
    _, steps, trials = _run(0.94, 2, max_runs=max_runs)
    assert len(steps) == max_runs and sorted(trials.started) == sorted(steps)


def test_without_a_pool_the_runs_go_one_at_a_time():
    _, steps, trials = _run(0.5, 1, pause=0.01)
    assert trials.started == steps and trials.most == 1


def test_an_upper_start_that_converges_drops_the_guess_beside_it():
    result, steps, trials = _run(0.96, 2)
    assert result == (0.95, float("inf")) and steps == [0.95]
    assert sorted(trials.started) == [0.475, 0.95]


def test_a_failing_trial_is_raised_in_the_caller():
    def trial(s):
        if s < 0.5:
            raise RuntimeError(f"run at {s} failed")
        return {"max_delta_theta": s, "converged": False}
    with ThreadPoolExecutor(2) as pool, pytest.raises(RuntimeError, match="failed"):
        _bisect(trial, 0.95, 0.02, 14, lambda entry: None, pool)

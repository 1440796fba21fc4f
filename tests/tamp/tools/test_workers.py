"""The shared warm-worker runtime (:mod:`tamp.tools.workers`) on its own: the job protocol, a
dead worker replaced, a job's time limit, scratch folders removed."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from tamp.tools.workers.call import Call, CallProgram, CallResult, error_text
from tamp.tools.workers.group import Died, WorkerGroup
from tamp.tools.workers.limits import JobTimeout, time_limit
from tamp.tools.workers.process import exit_text
from tamp.tools.workers.scratch import scratch_dir


def _job(x: int) -> tuple[int, int, str | None]:
    if x < 0:
        os._exit(-x)
    if x == 0:
        raise ValueError("zero\n is refused")
    return x * x, os.getpid(), scratch_dir()


def test_exit_texts():
    assert exit_text(None) == "exit status unknown"
    assert exit_text(3) == "exit status 3"
    assert exit_text(-9) == "killed by signal SIGKILL"
    assert error_text(ValueError("a\n b")) == "ValueError: a b"
    assert error_text(KeyError()) == "KeyError"


def test_time_limit_raises_in_the_block():
    with pytest.raises(JobTimeout), time_limit(0.05):
        time.sleep(2)
    with time_limit(None):
        pass


def test_a_group_answers_replaces_a_dead_worker_and_cleans_up():
    group = WorkerGroup(CallProgram(), 2, scratch_prefix="tamp-test-workers-")
    group.start()
    try:
        for tag, x in enumerate((3, 0, -5)):
            group.submit(Call(_job, x), tag)
            (got,) = group.wait()
            assert got[0] == tag
            if x > 0:
                value, pid, scratch = got[1].value
                assert value == 9 and pid != os.getpid()
                assert scratch is not None and Path(scratch).is_dir()
                root = Path(scratch).parent
            elif x == 0:
                assert got[1] == CallResult(error="ValueError: zero is refused")
            else:
                assert isinstance(got[1], Died) and got[1].how == "exit status 5"
        assert group.free == 2  # the dead worker was replaced
        group.submit(Call(_job, 2), "again")
        ((tag, result),) = group.wait()
        assert tag == "again" and result.value[0] == 4
    finally:
        group.close()
    assert not root.exists()

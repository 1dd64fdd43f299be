"""goalgrasp.parallel.run_tasks on local processes: setup once per worker, every result."""

from __future__ import annotations

import os

import pytest

from goalgrasp.parallel import check_backend, run_tasks

_state: dict = {}


def _setup(offset: int) -> None:
    _state["offset"] = offset
    _state["setups"] = _state.get("setups", 0) + 1


def _task(x: int) -> tuple[int, int, int]:
    return x + _state["offset"], os.getpid(), _state["setups"]


def test_in_process_runs_setup_once_and_keeps_the_order():
    _state.clear()
    results = list(run_tasks(_task, [3, 1, 2], setup=_setup, setup_args=(10,)))
    assert results == [(13, os.getpid(), 1), (11, os.getpid(), 1), (12, os.getpid(), 1)]


def test_worker_processes_each_run_setup_once():
    _state.clear()
    results = list(run_tasks(_task, range(8), setup=_setup, setup_args=(100,), workers=2))
    assert sorted(r[0] for r in results) == list(range(100, 108))
    pids = {r[1] for r in results}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert {r[2] for r in results} == {1}  # one setup per worker, whatever it ran
    assert "offset" not in _state  # the setup ran in the workers only


@pytest.mark.parametrize("workers, ray, message", [(0, None, "--workers must be at least 1"),
                                                   (True, None, "--workers"),
                                                   (1, " ", "--ray must be")])
def test_bad_backends_are_one_line_errors(workers, ray, message):
    with pytest.raises(ValueError, match=message):
        check_backend(workers, ray)
    with pytest.raises(ValueError, match=message):
        run_tasks(abs, [1], workers=workers, ray=ray)

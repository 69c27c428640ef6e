"""Fixtures of the console tests: a controller on fakes, and the web app on a free port."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from console_fakes import FakeWorlds, Recorder, fake_pipeline

from console.access import DataRoots
from console.controller import Controller
from console.session import SessionRecorder


@pytest.fixture
def make_controller(tmp_path: Path) -> Iterator[Callable[..., tuple[Controller, Recorder]]]:
    made: list[Controller] = []

    def make(start: bool = True, **world_kw: Any) -> tuple[Controller, Recorder]:
        ctl = Controller(recorder=SessionRecorder(tmp_path / f"session{len(made)}"),
                         speed=0.0, pipeline=fake_pipeline(), worlds=FakeWorlds(**world_kw),
                         data_roots=DataRoots.of([tmp_path]))
        rec = Recorder()
        ctl.add_view(rec)
        made.append(ctl)
        if start:
            assert ctl.start(seed=0)
            assert ctl.wait(60) and ctl.wait_backends(60)
            assert ctl.obs is not None and ctl.pipeline is not None, rec.notes
        return ctl, rec

    yield make
    for c in made:
        c.close()


@pytest.fixture
def make_app(tmp_path: Path) -> Iterator[Callable[..., Any]]:
    from console.app import ConsoleApp

    apps: list[Any] = []

    def make(robot: bool = False, start: bool = True, **world_kw: Any) -> Any:
        ctl = Controller(recorder=SessionRecorder(tmp_path / f"app_session{len(apps)}"),
                         speed=0.0, pipeline=fake_pipeline(), worlds=FakeWorlds(**world_kw),
                         data_roots=DataRoots.of([tmp_path]))
        app = ConsoleApp(ctl, port=0, robot=robot)
        apps.append(app)
        if start:
            assert app.start(seed=0)
            assert ctl.wait(60) and ctl.wait_backends(60)
            assert ctl.obs is not None and ctl.pipeline is not None, list(app.notifications)
        return app

    yield make
    for a in apps:
        a.close()

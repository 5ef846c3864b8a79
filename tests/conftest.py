"""Shared fixtures: the book's robot (with and without payload), its pinocchio model, and a REST client."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import pytest

from hexlab.model import RobotModel, build_model
from hexlab.robot import Robot, book_robot

if TYPE_CHECKING:  # the engine's tests do not load the web server
    from fastapi import FastAPI
    from fastapi.testclient import TestClient


@pytest.hookimpl(trylast=True)  # after -m and -k have deselected: only selected Docker tests start the build
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The Docker tests run last, their image built meanwhile (tests/docker_image.py), and the
    browser tests just before them: Chromium's software rendering would share the two cores with
    the build, and its tests wait for the page with timeouts."""
    if config.option.collectonly:
        return
    items.sort(
        key=lambda item: (item.get_closest_marker("docker") is not None, item.get_closest_marker("browser") is not None)
    )
    if any(item.get_closest_marker("docker") for item in items):
        from tests import docker_image

        docker_image.start()


@pytest.fixture(scope="session")
def robot() -> Robot:
    return book_robot()


@pytest.fixture(scope="session")
def robot_model(robot: Robot) -> RobotModel:
    return build_model(robot)


# ---- the REST API through FastAPI's TestClient ---------------------------------------------------
LOCAL = "http://127.0.0.1"
"""TestClient's base URL: the server answers only for loopback host names by default."""


def local_client(app: FastAPI) -> TestClient:
    """A TestClient on ``app`` that addresses it as ``127.0.0.1`` (use it as a context manager)."""
    from fastapi.testclient import TestClient

    return TestClient(app, base_url=LOCAL)


@pytest.fixture(scope="module")
def api_settings() -> dict[str, Any]:
    """The :class:`server.rest.settings.Settings` (besides ``data_dir``) of a module's ``client``;
    a test module overrides this fixture to change them."""
    return {"workers": 1}


@pytest.fixture(scope="module")
def client(api_settings: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """A TestClient on a fresh REST app (one per test module) with its own data directory."""
    from server.rest.api import create_app
    from server.rest.settings import Settings

    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("api-data"), **api_settings))
    with local_client(app) as c:
        yield c

"""Shared fixtures: the book's robot (with and without payload) and its pinocchio model."""

from __future__ import annotations

import pytest

from hexlab.model import RobotModel, build_model
from hexlab.robot import Robot, book_robot


@pytest.fixture(scope="session")
def robot() -> Robot:
    return book_robot()


@pytest.fixture(scope="session")
def robot_model(robot: Robot) -> RobotModel:
    return build_model(robot)

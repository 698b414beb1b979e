"""Fixtures shared by the test modules."""
import pytest
import yaml

from handarm_ros.core import load_model
from handarm_ros.core.model import default_model_path


@pytest.fixture(scope="module")
def model():
    """The default model, loaded once per test module."""
    return load_model()


@pytest.fixture(scope="module")
def raw():
    """The default model file as plain YAML data, for tests that edit a copy."""
    return yaml.safe_load(default_model_path().read_text())


# Real-rclpy fixture (test/_ros.py): a private context and executor per test.
from _ros import ros  # noqa: E402,F401

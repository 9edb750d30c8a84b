import pytest

from visservo import config


@pytest.fixture
def figure8():
    return config.load("figure8")


@pytest.fixture
def paper():
    return config.load("paper")

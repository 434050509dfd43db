"""`demo-planner demo` picks the DDS domain a second terminal can watch."""

from __future__ import annotations

import pytest

from demo_planner_ros.commands.demo import demo_domain_id


def test_exported_domain_is_honoured(monkeypatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert demo_domain_id(None) == 42
    assert demo_domain_id(7) == 7          # --domain-id wins


def test_without_an_exported_domain_one_is_picked(monkeypatch) -> None:
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert 1 <= demo_domain_id(None) <= 100


@pytest.mark.parametrize("value", ["abc", "-1", "300"])
def test_a_bad_exported_domain_is_refused_by_name(monkeypatch, value) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    with pytest.raises(SystemExit, match="ROS_DOMAIN_ID"):
        demo_domain_id(None)

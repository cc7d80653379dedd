import pytest

from physpose.names import (
    InvalidNameError,
    expand_topic_name,
    parse_remapping,
    remap_topic,
    validate_namespace,
    validate_node_name,
    validate_topic_name,
)


@pytest.mark.parametrize(
    ("name", "node", "ns", "expected"),
    [
        ("image", "cam", "/", "/image"),
        ("image", "cam", "/robot", "/robot/image"),
        ("/image", "cam", "/robot", "/image"),
        ("~/status", "cam", "/robot", "/robot/cam/status"),
        ("~", "cam", "/robot", "/robot/cam"),
        ("{node}/raw", "cam", "/a/b", "/a/b/cam/raw"),
        ("left/image_raw", "cam", "robot", "/robot/left/image_raw"),
    ],
)
def test_expansion(name: str, node: str, ns: str, expected: str) -> None:
    assert expand_topic_name(name, node, ns) == expected


@pytest.mark.parametrize("bad", ["", "/", "a//b", "a/", "1abc", "a/2b", "~foo", "a b", "a-b", "{nope}/x", "{node"])
def test_invalid_topic_names(bad: str) -> None:
    with pytest.raises(InvalidNameError):
        expand_topic_name(bad, "n", "/")


@pytest.mark.parametrize("bad", ["", "1node", "a/b", "a-b", "~"])
def test_invalid_node_names(bad: str) -> None:
    with pytest.raises(InvalidNameError):
        validate_node_name(bad)


def test_namespaces() -> None:
    assert validate_namespace("") == "/"
    assert validate_namespace("robot/arm") == "/robot/arm"
    with pytest.raises(InvalidNameError):
        validate_namespace("/robot/")
    with pytest.raises(InvalidNameError):
        validate_namespace("/ro bot")
    assert validate_topic_name("~/x") == "~/x"


def test_remapping_relative_absolute_and_node_specific() -> None:
    rules = [parse_remapping("image:=/camera/rgb"), parse_remapping("other:out:=/elsewhere")]
    assert remap_topic("/robot/image", rules, "cam", "/robot") == "/camera/rgb"
    assert remap_topic("/image", rules, "cam", "/robot") == "/image"  # the rule means /robot/image here
    assert remap_topic("/robot/out", rules, "cam", "/robot") == "/robot/out"  # rule is for node 'other'
    assert remap_topic("/robot/out", rules, "other", "/robot") == "/elsewhere"
    assert remap_topic("/robot/cam/x", {"~/x": "y"}, "cam", "/robot") == "/robot/y"


@pytest.mark.parametrize("bad", ["a=b", "a:=", ":=b", "a:=b c", "1n:a:=b"])
def test_bad_remapping_rules(bad: str) -> None:
    with pytest.raises(InvalidNameError):
        parse_remapping(bad)

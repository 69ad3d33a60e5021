"""What is installed, read without importlib.metadata (core/installed.py), is what
importlib.metadata says: the version of empc, and whether a distribution declares a study
plug-in; here and on a ``sys.path`` of made-up distributions."""

from __future__ import annotations

import importlib.metadata
import sys

import pytest

import empc_cli
from empc_cli.core import installed, runner


def _distribution(folder, name: str, files: dict[str, str]) -> None:
    (folder / name).mkdir(parents=True)
    for file, text in files.items():
        (folder / name / file).write_text(text)


def _metadata_version() -> str:
    try:
        return importlib.metadata.version("empc")
    except importlib.metadata.PackageNotFoundError:
        return "0.0.0+src"


@pytest.fixture
def made_up(tmp_path):
    """Three folders of distributions: the first empc on the path wins, its first Version
    header (names in any case, an egg-info folder's PKG-INFO; not empc_cli's, not a
    Version in the body); entry points of other groups only."""
    first, second, egg = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    scripts = "[console_scripts]\nempc = empc_cli.__main__:main\n"
    body = "Metadata-Version: 2.1\nName: empc\nVersion: 9.8.7\nVersion: 1\n\nVersion: 2\n"
    _distribution(first, "empc_cli-5.0.dist-info", {"METADATA": "Name: empc_cli\nVersion: 5.0\n"})
    _distribution(first, "EMPC-9.8.7.dist-info", {"METADATA": body, "entry_points.txt": scripts})
    _distribution(second, "empc-1.0.dist-info", {"METADATA": "Name: empc\nVersion: 1.0\n"})
    _distribution(egg, "empc.egg-info", {"PKG-INFO": "Name: empc\nversion:  3.2.dev1\n"})
    return tmp_path, first, second, egg


def test_the_version_is_the_one_importlib_metadata_finds(made_up, monkeypatch):
    assert empc_cli._version() == _metadata_version()
    tmp_path, first, second, egg = made_up
    # read by empc's own lookup, not by its fallback to importlib.metadata
    monkeypatch.setattr(empc_cli, "_metadata_version", lambda: pytest.fail("importlib.metadata"))
    for path, version in (([first, second], "9.8.7"), ([second], "1.0"), ([egg], "3.2.dev1")):
        monkeypatch.setattr(sys, "path", [str(tmp_path / "none"), *map(str, path)])
        assert empc_cli._version() == _metadata_version() == version


def test_what_it_cannot_read_is_left_to_importlib_metadata(made_up, monkeypatch):
    tmp_path, first, *_ = made_up
    (tmp_path / "archive.zip").write_bytes(b"")
    for path in ([str(tmp_path / "archive.zip"), str(first)], [str(tmp_path / "x.egg")]):
        monkeypatch.setattr(sys, "path", path)
        assert installed.version("empc") is None and installed.may_declare("g") is None
    monkeypatch.setattr(sys, "path", [str(tmp_path / "none")])
    assert installed.version("empc") is None  # not installed: importlib.metadata says so


def test_a_plugin_declaration_is_seen_as_importlib_metadata_sees_it(made_up, monkeypatch):
    tmp_path, first, second, egg = made_up
    group = runner.PLUGIN_GROUP
    monkeypatch.setattr(sys, "path", [str(first), str(second), str(egg)])
    assert installed.may_declare(group) is False
    assert not importlib.metadata.entry_points(group=group)
    # no declaration: the plug-ins are found empty without importlib.metadata's scan
    with monkeypatch.context() as patch:
        patch.setattr(importlib.metadata, "entry_points", lambda **kw: pytest.fail("scanned"))
        assert runner._plugin_studies() == []
    declared = f"[{group}]\nexample = no_such_module_for_empc\n"
    _distribution(second, "other-0.1.dist-info", {"entry_points.txt": declared})
    assert installed.may_declare(group) is True
    assert [p.name for p in importlib.metadata.entry_points(group=group)] == ["example"]

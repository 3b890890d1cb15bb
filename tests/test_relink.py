"""``contactlab relink``: missing images pointed at a folder, in one transaction, undoable."""

from __future__ import annotations

import shutil

import pytest
from PIL import Image

from contactlab.cli import main
from contactlab.errors import ContactLabError
from contactlab.io.importer import import_source
from contactlab.io.relink import relink_images
from contactlab.io.store import Project


def test_relink_missing_images(tmp_path, capsys):
    old, new = tmp_path / "old", tmp_path / "new"
    old.mkdir(), new.mkdir()
    for name in ("a", "b"):
        Image.new("RGB", (32, 24)).save(old / f"{name}.png")
    Image.new("RGB", (32, 24)).save(tmp_path / "c.jpg")
    with Project.create(tmp_path / "p") as project:
        import_source(project, old, "images")
        project.add_item("c", image=str(tmp_path / "gone" / "c.jpg"))
        project.add_item("d", image="nowhere/d.png")
    shutil.move(old / "a.png", new / "a.png")
    shutil.move(old / "b.png", new / "b.png")
    shutil.move(tmp_path / "c.jpg", new / "c.jpg")
    assert main(["relink", str(tmp_path / "p"), str(new)]) == 0
    out = capsys.readouterr().out
    assert "relinked 3 image(s)" in out and "still missing: d" in out
    with Project.open(tmp_path / "p") as project:
        assert [i.name for i in project.missing_images()] == ["d"]
        a = project.item_by_name("a")
        assert project.image_path(a).resolve() == (new / "a.png").resolve()
        assert (project.item_by_name("c").width, project.item_by_name("c").height) == (32, 24)
        entries = [e for e in project.history(entity="item") if e.action == "item.relink"]
        assert len(entries) == 3
        project.revert(entries[0])  # undoable like any edit
        assert entries[0].entity_id == a.id and project.item_by_name("a").image == entries[0].before["image"]
        assert relink_images(project, new).relinked == ["a"]


def test_relink_refuses_a_missing_folder(tmp_path):
    with Project.create(tmp_path / "p") as project:
        with pytest.raises(ContactLabError, match="image folder not found"):
            relink_images(project, tmp_path / "none")


def test_relink_is_all_or_nothing(tmp_path, monkeypatch):
    (tmp_path / "new").mkdir()
    for name in ("a", "b"):
        Image.new("RGB", (8, 8)).save(tmp_path / "new" / f"{name}.png")
    with Project.create(tmp_path / "p") as project:
        for name in ("a", "b"):
            project.add_item(name, image=f"gone/{name}.png")
        real, calls = project.update_item, []

        def failing_second(*args, **kwargs):
            calls.append(args)
            if len(calls) == 2:
                raise ContactLabError("disk full")
            return real(*args, **kwargs)

        monkeypatch.setattr(project, "update_item", failing_second)
        with pytest.raises(ContactLabError, match="disk full"):
            relink_images(project, tmp_path / "new")
        assert [i.image for i in project.items()] == ["gone/a.png", "gone/b.png"]
        assert not [e for e in project.history(entity="item") if e.action == "item.relink"]
